//! View-frustum culling of instances by bounding sphere, before anything reaches the GPU.
//!
//! On llvmpipe every drawn instance costs vertex shading and triangle setup on the CPU even
//! when none of its triangles is in view (the robot's own body behind its camera, the walls
//! behind it). An instance is skipped only when its bounding sphere lies entirely outside
//! one plane of the view frustum (with a margin), so it could not have produced a fragment:
//! the frame is the same bit for bit with or without culling.

use nalgebra::{Isometry3, Point3, Vector3};

use crate::camera::CameraSpec;
use crate::mesh::Mesh;
use crate::scene::Instance;

/// A mesh's bounding sphere in its own frame (centre of its bounding box, radius to the
/// farthest vertex).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Bounds {
    pub centre: [f64; 3],
    pub radius: f64,
}

impl Bounds {
    /// The bounds of `mesh`; an empty mesh gets a zero sphere at the origin.
    pub fn of(mesh: &Mesh) -> Self {
        let Some(first) = mesh.positions.first() else {
            return Self {
                centre: [0.0; 3],
                radius: 0.0,
            };
        };
        let (mut lo, mut hi) = (first.map(f64::from), first.map(f64::from));
        for p in &mesh.positions {
            for k in 0..3 {
                lo[k] = lo[k].min(f64::from(p[k]));
                hi[k] = hi[k].max(f64::from(p[k]));
            }
        }
        let centre = [0, 1, 2].map(|k| 0.5 * (lo[k] + hi[k]));
        let radius = mesh
            .positions
            .iter()
            .map(|p| {
                let d = [0, 1, 2].map(|k| f64::from(p[k]) - centre[k]);
                (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
            })
            .fold(0.0, f64::max);
        Self { centre, radius }
    }
}

/// The view frustum in the camera frame (OpenCV axes, +z forward): four side planes through
/// the optical centre (inward unit normals) and the near and far distances.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Frustum {
    sides: [Vector3<f64>; 4],
    near: f64,
    far: f64,
}

/// How far outside a plane (relative to the sphere's size and distance) a sphere must be
/// before it is culled: the projection works in f32 on the GPU, so stay well clear of
/// the boundary.
const MARGIN_REL: f64 = 1e-3;
/// The absolute part of the margin, metres.
const MARGIN_ABS: f64 = 1e-3;

impl Frustum {
    /// The frustum of `camera`: image edges at `u = 0`, `u = width`, `v = 0`, `v = height`.
    pub fn of(camera: &CameraSpec) -> Self {
        let k = camera.intrinsics();
        let (w, h) = (f64::from(k.width), f64::from(k.height));
        // Inside the left edge: u = fx x / z + cx >= 0, i.e. fx x + cx z >= 0; and so on.
        let sides = [
            Vector3::new(k.fx, 0.0, k.cx),
            Vector3::new(-k.fx, 0.0, w - k.cx),
            Vector3::new(0.0, k.fy, k.cy),
            Vector3::new(0.0, -k.fy, h - k.cy),
        ]
        .map(|n| n.normalize());
        Self {
            sides,
            near: f64::from(camera.near_m),
            far: f64::from(camera.far_m),
        }
    }

    /// Whether `instance` (of a mesh with `bounds`) certainly has no fragment in view.
    /// Non-finite poses or scales are never culled, so the renderer still reports them.
    pub fn excludes(
        &self,
        instance: &Instance,
        bounds: &Bounds,
        camera_from_world: &Isometry3<f64>,
    ) -> bool {
        let s = instance.scale.cast::<f64>();
        let c = bounds.centre;
        let local = Point3::new(s.x * c[0], s.y * c[1], s.z * c[2]);
        let world = instance.world_from_mesh.cast::<f64>() * local;
        let p = camera_from_world * world;
        let r = bounds.radius * s.abs().max();
        if !(p.coords.iter().all(|v| v.is_finite()) && r.is_finite()) {
            return false;
        }
        let margin = r + MARGIN_REL * (r + p.coords.norm()) + MARGIN_ABS;
        p.z < self.near - margin
            || p.z > self.far + margin
            || self.sides.iter().any(|n| n.dot(&p.coords) < -margin)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::MeshId;
    use nalgebra::{Translation3, UnitQuaternion};

    fn camera() -> CameraSpec {
        CameraSpec {
            width: 160,
            height: 120,
            fov_x_rad: 1.2,
            near_m: 0.05,
            far_m: 20.0,
            world_from_camera: Isometry3::identity(),
        }
    }

    fn unit_cube() -> Bounds {
        Bounds::of(&Mesh::unit_box())
    }

    fn at(x: f32, y: f32, z: f32, scale: f32) -> Instance {
        let mut i = Instance::new(
            MeshId(0),
            Isometry3::from_parts(Translation3::new(x, y, z), UnitQuaternion::identity()),
        );
        i.scale = Vector3::new(scale, scale, scale);
        i
    }

    #[test]
    fn bounds_of_the_unit_box() {
        let b = unit_cube();
        assert_eq!(b.centre, [0.0; 3]);
        assert!((b.radius - 0.75f64.sqrt()).abs() < 1e-7);
    }

    #[test]
    fn keeps_what_is_in_view_or_straddles_an_edge() {
        let f = Frustum::of(&camera());
        let id = Isometry3::identity();
        let b = unit_cube();
        assert!(!f.excludes(&at(0.0, 0.0, 3.0, 1.0), &b, &id));
        // Centre just outside the right edge (x/z = tan(0.6) = 0.684), surface inside.
        assert!(!f.excludes(&at(2.3, 0.0, 3.0, 1.0), &b, &id));
        // Around the camera itself.
        assert!(!f.excludes(&at(0.0, 0.0, 0.0, 1.0), &b, &id));
        // Beyond the far plane by less than the radius.
        assert!(!f.excludes(&at(0.0, 0.0, 20.3, 1.0), &b, &id));
    }

    #[test]
    fn culls_what_is_behind_beside_or_beyond() {
        let f = Frustum::of(&camera());
        let id = Isometry3::identity();
        let b = unit_cube();
        assert!(f.excludes(&at(0.0, 0.0, -2.0, 1.0), &b, &id));
        assert!(f.excludes(&at(5.0, 0.0, 3.0, 1.0), &b, &id));
        assert!(f.excludes(&at(-5.0, 0.0, 3.0, 1.0), &b, &id));
        assert!(f.excludes(&at(0.0, 4.0, 3.0, 1.0), &b, &id));
        assert!(f.excludes(&at(0.0, -4.0, 3.0, 1.0), &b, &id));
        assert!(f.excludes(&at(0.0, 0.0, 25.0, 1.0), &b, &id));
        // The scale grows the sphere: a big box beside the view reaches into it.
        assert!(!f.excludes(&at(5.0, 0.0, 3.0, 6.0), &b, &id));
    }

    #[test]
    fn the_camera_pose_moves_the_frustum() {
        let f = Frustum::of(&camera());
        let b = unit_cube();
        // A camera turned around (180 degrees about y) sees what was behind it.
        let turned = Isometry3::from_parts(
            Translation3::identity(),
            UnitQuaternion::from_axis_angle(&Vector3::y_axis(), std::f64::consts::PI),
        );
        let behind = at(0.0, 0.0, -3.0, 1.0);
        assert!(f.excludes(&behind, &b, &Isometry3::identity()));
        assert!(!f.excludes(&behind, &b, &turned.inverse()));
    }

    #[test]
    fn non_finite_instances_are_never_culled() {
        let f = Frustum::of(&camera());
        let id = Isometry3::identity();
        let b = unit_cube();
        assert!(!f.excludes(&at(f32::NAN, 0.0, -2.0, 1.0), &b, &id));
        assert!(!f.excludes(&at(0.0, 0.0, -2.0, f32::NAN), &b, &id));
        assert!(!f.excludes(&at(0.0, 0.0, f32::INFINITY, 1.0), &b, &id));
        assert!(!f.excludes(&at(0.0, 0.0, -2.0, f32::INFINITY), &b, &id));
    }
}
