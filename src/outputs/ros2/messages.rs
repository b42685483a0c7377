//! ROS 2's message definitions (`ros2msg` text, with their dependencies as rosbag2 stores
//! them) and the serde structs that serialise to their CDR, field for field.

use nalgebra::Isometry3;
use serde::Serialize;
use serde::ser::{SerializeTuple, Serializer};

const TIME: &str = "int32 sec\nuint32 nanosec";
const HEADER: &str = "builtin_interfaces/Time stamp\nstring frame_id";
const VECTOR3: &str = "float64 x\nfloat64 y\nfloat64 z";
const QUATERNION: &str = "float64 x\nfloat64 y\nfloat64 z\nfloat64 w";
const POSE: &str = "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation";
const TWIST: &str = "geometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular";

/// A message type: its name and its `ros2msg` schema text (the definition, then every
/// type it uses, each after rosbag2's separator line).
pub(super) struct MsgType {
    pub(super) name: &'static str,
    pub(super) definition: &'static str,
    pub(super) uses: &'static [(&'static str, &'static str)],
}

impl MsgType {
    pub(super) fn schema(&self) -> String {
        let mut s = self.definition.to_string();
        for (name, text) in self.uses {
            s.push_str("\n================================================================================\nMSG: ");
            s.push_str(name);
            s.push('\n');
            s.push_str(text);
        }
        s.push('\n');
        s
    }
}

const STAMPED: [(&str, &str); 2] = [
    ("std_msgs/Header", HEADER),
    ("builtin_interfaces/Time", TIME),
];

pub(super) const IMAGE: MsgType = MsgType {
    name: "sensor_msgs/msg/Image",
    definition: "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\nuint8 is_bigendian\nuint32 step\nuint8[] data",
    uses: &STAMPED,
};
pub(super) const CAMERA_INFO: MsgType = MsgType {
    name: "sensor_msgs/msg/CameraInfo",
    definition: "std_msgs/Header header\nuint32 height\nuint32 width\nstring distortion_model\nfloat64[] d\nfloat64[9] k\nfloat64[9] r\nfloat64[12] p\nuint32 binning_x\nuint32 binning_y\nsensor_msgs/RegionOfInterest roi",
    uses: &[
        ("std_msgs/Header", HEADER),
        ("builtin_interfaces/Time", TIME),
        (
            "sensor_msgs/RegionOfInterest",
            "uint32 x_offset\nuint32 y_offset\nuint32 height\nuint32 width\nbool do_rectify",
        ),
    ],
};
pub(super) const TF_MESSAGE: MsgType = MsgType {
    name: "tf2_msgs/msg/TFMessage",
    definition: "geometry_msgs/TransformStamped[] transforms",
    uses: &[
        (
            "geometry_msgs/TransformStamped",
            "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/Transform transform",
        ),
        ("std_msgs/Header", HEADER),
        ("builtin_interfaces/Time", TIME),
        (
            "geometry_msgs/Transform",
            "geometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation",
        ),
        ("geometry_msgs/Vector3", VECTOR3),
        ("geometry_msgs/Quaternion", QUATERNION),
    ],
};
pub(super) const ODOMETRY: MsgType = MsgType {
    name: "nav_msgs/msg/Odometry",
    definition: "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/PoseWithCovariance pose\ngeometry_msgs/TwistWithCovariance twist",
    uses: &[
        ("std_msgs/Header", HEADER),
        ("builtin_interfaces/Time", TIME),
        (
            "geometry_msgs/PoseWithCovariance",
            "geometry_msgs/Pose pose\nfloat64[36] covariance",
        ),
        ("geometry_msgs/Pose", POSE),
        ("geometry_msgs/Point", VECTOR3),
        ("geometry_msgs/Quaternion", QUATERNION),
        (
            "geometry_msgs/TwistWithCovariance",
            "geometry_msgs/Twist twist\nfloat64[36] covariance",
        ),
        ("geometry_msgs/Twist", TWIST),
        ("geometry_msgs/Vector3", VECTOR3),
    ],
};
pub(super) const PATH: MsgType = MsgType {
    name: "nav_msgs/msg/Path",
    definition: "std_msgs/Header header\ngeometry_msgs/PoseStamped[] poses",
    uses: &[
        ("std_msgs/Header", HEADER),
        ("builtin_interfaces/Time", TIME),
        (
            "geometry_msgs/PoseStamped",
            "std_msgs/Header header\ngeometry_msgs/Pose pose",
        ),
        ("geometry_msgs/Pose", POSE),
        ("geometry_msgs/Point", VECTOR3),
        ("geometry_msgs/Quaternion", QUATERNION),
    ],
};
pub(super) const OCCUPANCY_GRID: MsgType = MsgType {
    name: "nav_msgs/msg/OccupancyGrid",
    definition: "std_msgs/Header header\nnav_msgs/MapMetaData info\nint8[] data",
    uses: &[
        ("std_msgs/Header", HEADER),
        ("builtin_interfaces/Time", TIME),
        (
            "nav_msgs/MapMetaData",
            "builtin_interfaces/Time map_load_time\nfloat32 resolution\nuint32 width\nuint32 height\ngeometry_msgs/Pose origin",
        ),
        ("geometry_msgs/Pose", POSE),
        ("geometry_msgs/Point", VECTOR3),
        ("geometry_msgs/Quaternion", QUATERNION),
    ],
};
pub(super) const TWIST_MSG: MsgType = MsgType {
    name: "geometry_msgs/msg/Twist",
    definition: TWIST,
    uses: &[("geometry_msgs/Vector3", VECTOR3)],
};
pub(super) const JOINT_STATE: MsgType = MsgType {
    name: "sensor_msgs/msg/JointState",
    definition: "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort",
    uses: &STAMPED,
};
pub(super) const WRENCH_STAMPED: MsgType = MsgType {
    name: "geometry_msgs/msg/WrenchStamped",
    definition: "std_msgs/Header header\ngeometry_msgs/Wrench wrench",
    uses: &[
        ("std_msgs/Header", HEADER),
        ("builtin_interfaces/Time", TIME),
        (
            "geometry_msgs/Wrench",
            "geometry_msgs/Vector3 force\ngeometry_msgs/Vector3 torque",
        ),
        ("geometry_msgs/Vector3", VECTOR3),
    ],
};

// The messages, field for field as their definitions above (CDR is positional).

#[derive(Serialize, Clone, Copy)]
pub(super) struct Time {
    pub(super) sec: i32,
    pub(super) nanosec: u32,
}

#[derive(Serialize)]
pub(super) struct Header<'a> {
    pub(super) stamp: Time,
    pub(super) frame_id: &'a str,
}

/// `uint8[]` / `int8[]`: a length, then the bytes.
pub(super) struct Bytes<'a>(pub(super) &'a [u8]);

impl Serialize for Bytes<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_bytes(self.0)
    }
}

/// `float64[N]`: the values without a length.
pub(super) struct Fixed<'a>(pub(super) &'a [f64]);

impl Serialize for Fixed<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut t = s.serialize_tuple(self.0.len())?;
        for v in self.0 {
            t.serialize_element(v)?;
        }
        t.end()
    }
}

#[derive(Serialize)]
pub(super) struct Image<'a> {
    pub(super) header: Header<'a>,
    pub(super) height: u32,
    pub(super) width: u32,
    pub(super) encoding: &'a str,
    pub(super) is_bigendian: u8,
    pub(super) step: u32,
    pub(super) data: Bytes<'a>,
}

#[derive(Serialize)]
pub(super) struct RegionOfInterest {
    pub(super) x_offset: u32,
    pub(super) y_offset: u32,
    pub(super) height: u32,
    pub(super) width: u32,
    pub(super) do_rectify: bool,
}

#[derive(Serialize)]
pub(super) struct CameraInfo<'a> {
    pub(super) header: Header<'a>,
    pub(super) height: u32,
    pub(super) width: u32,
    pub(super) distortion_model: &'a str,
    pub(super) d: Vec<f64>,
    pub(super) k: Fixed<'a>,
    pub(super) r: Fixed<'a>,
    pub(super) p: Fixed<'a>,
    pub(super) binning_x: u32,
    pub(super) binning_y: u32,
    pub(super) roi: RegionOfInterest,
}

#[derive(Serialize, Clone, Copy)]
pub(super) struct Vector3 {
    pub(super) x: f64,
    pub(super) y: f64,
    pub(super) z: f64,
}

#[derive(Serialize, Clone, Copy)]
pub(super) struct Quaternion {
    pub(super) x: f64,
    pub(super) y: f64,
    pub(super) z: f64,
    pub(super) w: f64,
}

#[derive(Serialize, Clone, Copy)]
pub(super) struct Pose {
    pub(super) position: Vector3,
    pub(super) orientation: Quaternion,
}

impl Pose {
    pub(super) fn of(p: &Isometry3<f64>) -> Self {
        let (t, q) = (p.translation.vector, p.rotation.coords);
        Pose {
            position: Vector3 {
                x: t.x,
                y: t.y,
                z: t.z,
            },
            orientation: Quaternion {
                x: q.x,
                y: q.y,
                z: q.z,
                w: q.w,
            },
        }
    }
}

#[derive(Serialize)]
pub(super) struct TransformStamped<'a> {
    pub(super) header: Header<'a>,
    pub(super) child_frame_id: String,
    pub(super) translation: Vector3,
    pub(super) rotation: Quaternion,
}

#[derive(Serialize)]
pub(super) struct TfMessage<'a> {
    pub(super) transforms: Vec<TransformStamped<'a>>,
}

#[derive(Serialize, Clone, Copy)]
pub(super) struct Twist {
    pub(super) linear: Vector3,
    pub(super) angular: Vector3,
}

#[derive(Serialize)]
pub(super) struct Odometry<'a> {
    pub(super) header: Header<'a>,
    pub(super) child_frame_id: &'a str,
    pub(super) pose: Pose,
    pub(super) pose_covariance: Fixed<'a>,
    pub(super) twist: Twist,
    pub(super) twist_covariance: Fixed<'a>,
}

#[derive(Serialize)]
pub(super) struct PoseStamped<'a> {
    pub(super) header: Header<'a>,
    pub(super) pose: Pose,
}

#[derive(Serialize)]
pub(super) struct PathMsg<'a> {
    pub(super) header: Header<'a>,
    pub(super) poses: Vec<PoseStamped<'a>>,
}

#[derive(Serialize)]
pub(super) struct OccupancyGrid<'a> {
    pub(super) header: Header<'a>,
    pub(super) map_load_time: Time,
    pub(super) resolution: f32,
    pub(super) width: u32,
    pub(super) height: u32,
    pub(super) origin: Pose,
    pub(super) data: Bytes<'a>,
}

#[derive(Serialize)]
pub(super) struct JointState<'a> {
    pub(super) header: Header<'a>,
    pub(super) name: &'a [String],
    pub(super) position: &'a [f64],
    pub(super) velocity: &'a [f64],
    pub(super) effort: &'a [f64],
}

#[derive(Serialize)]
pub(super) struct WrenchStamped<'a> {
    pub(super) header: Header<'a>,
    pub(super) force: Vector3,
    pub(super) torque: Vector3,
}

pub(super) fn vector(v: [f64; 3]) -> Vector3 {
    Vector3 {
        x: v[0],
        y: v[1],
        z: v[2],
    }
}

pub(super) fn time(t_ns: u64) -> Time {
    Time {
        sec: (t_ns / 1_000_000_000) as i32,
        nanosec: (t_ns % 1_000_000_000) as u32,
    }
}
