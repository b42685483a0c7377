//! The scenario schema. Every struct denies unknown fields; omitted fields take the
//! documented defaults of their `Default` impl. Units are in the field names.

use roboloop_control::GoToGoalParams;
use roboloop_sim::{
    Appearance, DiffDriveParams, Motion, PhysicsSettings, SemanticClass, ShapeSpec,
};
use serde::{Deserialize, Serialize};

mod sensors;
pub use sensors::*;

/// The version of the schema this build reads.
pub const SCHEMA_VERSION: u32 = 1;

/// A whole run: world, robots, tasks and randomisation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Must equal [`SCHEMA_VERSION`].
    pub schema_version: u32,
    /// Short name, used in reports.
    pub name: String,
    /// Free text.
    #[serde(default)]
    pub description: String,
    /// Seed of every random stream of the run (`--seed` overrides it).
    pub seed: u64,
    /// Physics time step and solver settings.
    #[serde(default)]
    pub physics: PhysicsSettings,
    /// Simulated time after which the run stops, seconds.
    pub duration_secs: f64,
    /// Ground, walls and obstacles.
    pub world: WorldSpec,
    /// Lights for the renderer.
    #[serde(default)]
    pub lights: LightsSpec,
    /// The robots, each with sensors, perception, controller and task.
    pub robots: Vec<RobotSpec>,
    /// Domain-randomisation ranges, sampled from the seed.
    #[serde(default)]
    pub randomization: RandomizationSpec,
    /// What the run writes.
    #[serde(default)]
    pub output: OutputSpec,
    /// A world generator: the scenario is then a template, and each seed compiles to a new
    /// world drawn from it (`roboloop generate` writes the concrete scenario).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub generator: Option<crate::scenario::generate::Generator>,
}

/// The static world.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorldSpec {
    /// The floor, a rectangle centred at the origin with its top face at z = 0. It may be
    /// left out when a `road` brings its own ground.
    #[serde(default)]
    pub ground: Option<GroundSpec>,
    /// A road on grass (the quadrotor's task): its surface is class `Road`, the grass
    /// `Terrain`. Without `ground`, the grass around the road is the ground.
    #[serde(default)]
    pub road: Option<roboloop_sim::RoadSpec>,
    /// Walls as straight segments on the floor.
    #[serde(default)]
    pub walls: Vec<WallSpec>,
    /// Boxes, cylinders, balls, capsules and meshes, fixed or moving.
    #[serde(default)]
    pub obstacles: Vec<ObstacleSpec>,
}

/// The floor.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GroundSpec {
    /// Size along x and y, metres.
    pub size_m: [f64; 2],
    /// Look (default: grey floor tiles).
    #[serde(default = "floor_appearance")]
    pub appearance: Appearance,
    /// Friction coefficient (default 0.8).
    #[serde(default = "default_friction")]
    pub friction: f64,
}

fn floor_appearance() -> Appearance {
    Appearance {
        color: [0.75, 0.75, 0.72],
        secondary_color: [0.55, 0.55, 0.52],
        texture: roboloop_sim::TextureKind::FloorTiles,
        texture_scale_m: 0.5,
        specular: 0.1,
    }
}

fn default_friction() -> f64 {
    0.8
}

/// A wall from `from_m` to `to_m` on the floor.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WallSpec {
    /// Start point (x, y), metres.
    pub from_m: [f64; 2],
    /// End point (x, y), metres.
    pub to_m: [f64; 2],
    /// Height, metres (default 0.5).
    #[serde(default = "default_wall_height")]
    pub height_m: f64,
    /// Thickness, metres (default 0.05).
    #[serde(default = "default_wall_thickness")]
    pub thickness_m: f64,
    /// Look (default: painted wall).
    #[serde(default = "wall_appearance")]
    pub appearance: Appearance,
}

fn default_wall_height() -> f64 {
    0.5
}

fn default_wall_thickness() -> f64 {
    0.05
}

fn wall_appearance() -> Appearance {
    Appearance {
        color: [0.85, 0.83, 0.78],
        texture: roboloop_sim::TextureKind::Wall,
        ..Appearance::default()
    }
}

/// An obstacle.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObstacleSpec {
    /// Unique name.
    pub name: String,
    /// Shape (lengths in metres).
    pub shape: ShapeSpec,
    /// Centre of the shape, world frame, metres (z = half height rests it on the floor).
    pub position_m: [f64; 3],
    /// Orientation as roll, pitch, yaw about the world axes, degrees (default 0).
    #[serde(default)]
    pub rpy_deg: [f64; 3],
    /// Look (default: plain grey).
    #[serde(default)]
    pub appearance: Appearance,
    /// Semantic class (default `Obstacle`).
    #[serde(default = "obstacle_class")]
    pub class: SemanticClass,
    /// Friction coefficient (default 0.8).
    #[serde(default = "default_friction")]
    pub friction: f64,
    /// `None` (default) for a fixed obstacle, or a kinematic motion.
    #[serde(default)]
    pub motion: Option<Motion>,
}

fn obstacle_class() -> SemanticClass {
    SemanticClass::Obstacle
}

/// Lights for the renderer.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LightsSpec {
    /// Ambient light, linear RGB.
    pub ambient: [f32; 3],
    /// Directional lights.
    pub directional: Vec<DirectionalLightSpec>,
}

impl Default for LightsSpec {
    fn default() -> Self {
        Self {
            ambient: [0.3, 0.3, 0.3],
            directional: vec![DirectionalLightSpec::default()],
        }
    }
}

/// A light at infinity.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DirectionalLightSpec {
    /// Direction the light travels in, world frame (need not be normalised).
    pub direction: [f64; 3],
    /// Colour, linear RGB.
    pub color: [f32; 3],
    /// Intensity multiplier.
    pub intensity: f32,
}

impl Default for DirectionalLightSpec {
    fn default() -> Self {
        Self {
            direction: [-0.3, -0.2, -1.0],
            color: [1.0, 1.0, 1.0],
            intensity: 0.8,
        }
    }
}

/// One robot.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotSpec {
    /// Unique name.
    pub name: String,
    /// The kind of robot and its physical parameters.
    pub kind: RobotKind,
    /// Where it starts (the arm's base pose is in its `kind`).
    #[serde(default)]
    pub start: StartSpec,
    /// Its sensors.
    #[serde(default)]
    pub sensors: SensorsSpec,
    /// Where its labels come from.
    #[serde(default)]
    pub perception: PerceptionSpec,
    /// The semantic classes its segmentation calls positive (default by kind: `[Floor]`
    /// for the wheeled robot). Ground-truth masks, datasets and `mask_iou` use them.
    #[serde(default)]
    pub positive_classes: Option<Vec<SemanticClass>>,
    /// Its controller.
    pub controller: ControllerSpec,
    /// What it must do.
    #[serde(default)]
    pub task: TaskSpec,
}

/// The robot kinds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum RobotKind {
    /// The three-wheeled differential-drive robot.
    DiffDrive(DiffDriveParams),
    /// The X-configuration quadrotor (PX4-like flight stack).
    Quadrotor(roboloop_sim::QuadrotorParams),
    /// The 7-DOF Panda-like arm with its peg-in-hole task (arm, workpiece, controller).
    Arm(Box<crate::scenario::arm::ArmTaskSpec>),
}

impl RobotKind {
    /// The kind's place in a compiled model's robot order: wheeled robots, quadrotors,
    /// arms.
    pub fn rank(&self) -> u8 {
        match self {
            RobotKind::DiffDrive(_) => 0,
            RobotKind::Quadrotor(_) => 1,
            RobotKind::Arm(_) => 2,
        }
    }
}

/// A start pose on the floor.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StartSpec {
    /// Position (x, y), metres.
    pub position_m: [f64; 2],
    /// Heading about +Z, degrees (default 0: facing +x).
    #[serde(default)]
    pub yaw_deg: f64,
    /// Start on the road, this far along its centre line, metres, instead of at
    /// `position_m` (facing along the road, `yaw_deg` added).
    #[serde(default)]
    pub along_road_m: Option<f64>,
}

fn is_zero(v: &f32) -> bool {
    *v == 0.0
}

/// Where a robot's segmentation labels come from.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub enum PerceptionSpec {
    /// The renderer's ground-truth class ids.
    #[default]
    GroundTruth,
    /// A trained segmentation model file (path relative to the scenario file), run on
    /// each camera frame in place of the labels; `mask_iou` scores it against them.
    Model {
        /// The model weights.
        path: String,
        /// The decision threshold on the logit difference (positive class - the other): a
        /// pixel is positive where the difference exceeds it. 0 (the default) is the
        /// argmax; above 0 the mask keeps only the pixels the model is surer of (for the
        /// floor: less floor, more obstacle). Choose it on validation worlds
        /// (docs/protocol.md). Binary-SegNet and its real twin only.
        #[serde(default, skip_serializing_if = "is_zero")]
        threshold_logit: f32,
    },
    /// The caller supplies the mask for each frame (the library's
    /// `session::Session::set_mask`, or a Python function through the `roboloop` Python
    /// package); `mask_iou` scores it against the labels. A command-line run has no
    /// caller, so it ends with an error at the first frame.
    External,
}

/// A robot's controller.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[allow(clippy::large_enum_variant, reason = "read once per scenario")]
pub enum ControllerSpec {
    /// The camera pipeline: floor mask -> bird's-eye grid -> A* with a safety cost ->
    /// smoothing -> adaptive DWA (needs a camera).
    Navigation(NavigationSpec),
    /// The quadrotor's road following (edrsnet-uav-road-following.txt Section III-E):
    /// road mask -> RENA boundaries and target point -> PID velocity and yaw-rate
    /// setpoints -> PX4-like cascade -> mixer -> rotors (needs a camera).
    RoadFollowing(RoadFollowingSpec),
    /// The arm's peg-in-hole sequence: approach, search, admittance insertion, for every
    /// hole (tuned in the `Arm` kind).
    PegInHole,
    /// Follow waypoints, then the goal, on the ground-truth pose.
    GoToGoal {
        /// Controller rate, Hz; must divide the physics rate.
        rate_hz: f64,
        /// Intermediate targets (x, y), metres.
        #[serde(default)]
        waypoints_m: Vec<[f64; 2]>,
        /// Gains and limits.
        #[serde(default)]
        tuning: GoToGoalParams,
    },
    /// Commands come from the caller at `rate_hz` (the library's
    /// `session::Session::set_command`, or the Python package's `step(action)`), held
    /// between calls; the rest of the loop (sensing, perception, physics, the task) runs
    /// unchanged. A command-line run has no caller, so it ends with an error at the first
    /// control instant.
    External(ExternalSpec),
}

/// An external controller: the rate its commands are taken at.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExternalSpec {
    /// Command rate, Hz; must divide the physics rate. For the quadrotor, the offboard
    /// setpoint rate (it takes off by itself first and takes commands once it holds).
    pub rate_hz: f64,
    /// The quadrotor's take-off altitude above the ground, metres (default: the
    /// RoadFollowing default). Ignored by other kinds.
    #[serde(default)]
    pub altitude_m: Option<f64>,
}

/// Tuning of the quadrotor's road following.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RoadFollowingSpec {
    /// Flight altitude above the ground, metres.
    pub altitude_m: f64,
    /// Guidance rate, Hz (the paper's MAVROS interval of 25 ms is 40 Hz); must divide the
    /// physics rate. The PX4 rate loop runs at the physics rate.
    pub guidance_rate_hz: f64,
    /// PX4 parameters, with PX4's names and defaults. `MPC_THR_HOVER` is replaced by the
    /// vehicle's true hover command unless `keep_hover_thrust` is set.
    pub px4: roboloop_control::px4::Px4Params,
    /// Keep `px4.MPC_THR_HOVER` as given instead of the vehicle's true hover command.
    pub keep_hover_thrust: bool,
    /// The Section III-E PID guidance.
    pub guidance: roboloop_control::px4::RenaGuidanceParams,
    /// RENA's boundary extraction.
    pub rena: roboloop_perception::RenaParams,
}

impl Default for RoadFollowingSpec {
    fn default() -> Self {
        Self {
            altitude_m: 8.0,
            guidance_rate_hz: 40.0,
            px4: roboloop_control::px4::Px4Params::default(),
            keep_hover_thrust: false,
            guidance: roboloop_control::px4::RenaGuidanceParams::default(),
            rena: roboloop_perception::RenaParams::default(),
        }
    }
}

/// Tuning of the camera navigation pipeline.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NavigationSpec {
    /// DWA rate, Hz; must divide the physics rate (its control period follows from it).
    pub rate_hz: f64,
    /// Global replanning rate, Hz; must divide the physics rate. A* also reruns whenever
    /// DWA finds the way blocked.
    pub planner_rate_hz: f64,
    /// Cell side of the world grid and of the bird's-eye view, metres.
    pub map_resolution_m: f64,
    /// Bird's-eye view depth ahead of the robot (and half-width), metres.
    pub view_range_m: f64,
    /// Obstacle boundaries farther than this from the camera are not marked, metres (as
    /// nav2's `obstacle_max_range`); the floor before them still is, out to
    /// `view_range_m`. One image row spans ever more floor with range (14 cm at 1.5 m for
    /// the rover's 160 x 120 camera), so far boundaries are coarse, and there a learned
    /// mask's one-pixel errors put obstacles on open floor: measured on `mr_scenario2.ron`
    /// with the floor model, 14 % of the boundary cells at 1.0-1.25 m and 30-65 % beyond
    /// 1.25 m lay off every obstacle (under 1 % with ground-truth labels).
    pub obstacle_range_m: f64,
    /// Time constant, seconds, with which obstacle cells out of the camera's view fade
    /// (their log-odds multiplied by `exp(-frame period / obstacle_memory_secs)` per
    /// frame), so that a person who walked on while out of sight does not stay in the map
    /// (about 1.7 time constants turn a certain obstacle free). Default: none, an
    /// obstacle stays until the camera sees the floor there again (as nav2's obstacle
    /// layer); static obstacles out of view then fade too, and are remapped when seen.
    pub obstacle_memory_secs: Option<f64>,
    /// Radius of the disc that closes the floor mask, pixels (0: no closing).
    pub mask_closing_px: u32,
    /// Obstacle specks in the floor mask smaller than this many pixels (8-connected
    /// components of non-floor pixels) are turned to floor after the closing, 0 (the
    /// default) for none. Unlike a closing, which fills every non-floor region narrower
    /// than its disc, this keeps thin tall obstacles: a 4 cm chair leg 1 m away is 3 px
    /// wide in the rover's 160 x 120 image and vanishes under a closing of radius 2, but
    /// it spans tens of rows, so its area is far above a speck's.
    pub mask_fill_holes_px: u32,
    /// Occupancy probability given to a cell seen as floor.
    pub free_probability: f32,
    /// Floor seen close to the camera, given less weight than `free_probability` (none by
    /// default). A learned mask errs at close range in one way above all: when an
    /// obstacle fills the bottom of the image, its lower part is taken for floor, and
    /// the few frames before a collision then erase the obstacle the map held since it
    /// was seen from afar. Every cell the rover reaches was seen from farther first, so
    /// close floor evidence adds little that the map lacks.
    pub near_free: Option<NearFree>,
    /// Occupancy probability given to a cell seen as an obstacle boundary within
    /// `confident_range_m` of the camera.
    pub occupied_probability: f32,
    /// Obstacle boundaries up to this far from the camera are marked with
    /// `occupied_probability`, those beyond it (out to `obstacle_range_m`) with
    /// `far_occupied_probability`, metres. Far boundaries are where a learned mask errs:
    /// one image row spans ever more floor with range, and a pixel's error there puts a
    /// boundary cell on open floor in one frame and not the next.
    pub confident_range_m: f64,
    /// Occupancy probability given to a cell seen as an obstacle boundary beyond
    /// `confident_range_m`. The default, 0.62, lies below the map's 0.65 obstacle
    /// threshold: one such frame alone does not make an obstacle, two in a row do
    /// (log-odds 0.49 each against the threshold's 0.62), so a one-frame error cannot
    /// close a gap. With the floor model on `mr_scenario2.ron` such errors had closed the
    /// passages in the perceived map, and A* found no path in up to 90 % of its plans.
    pub far_occupied_probability: f32,
    /// Each obstacle boundary seen in a frame is extended this far towards the camera,
    /// metres (0). The bird's-eye view places an obstacle where the floor ends in the
    /// image; an obstacle whose widest part overhangs its floor contact (a ball, a capsule
    /// lying down) then lands up to its overhang behind its near side. This conservative
    /// rule marks the cells that far in front of the boundary as obstacles.
    pub obstacle_overhang_m: f64,
    /// Where the bird's-eye view's ground homography comes from: `Calibrated` (the
    /// default, as the papers do it: when the run starts the camera renders a
    /// checkerboard lying on the floor in front of the robot, the board's inner corners
    /// are found to sub-pixel accuracy, and `H` is their DLT fit refined by
    /// Levenberg-Marquardt) or `Analytic` (`H = K [r1 r2 t]` from the camera's intrinsics
    /// and mount).
    pub homography: HomographySource,
    /// Which pose the map, A* and DWA work on: `Odometry` (the default: the robot's own
    /// dead reckoning from its wheel encoders, drifting as the wheels slip and as its
    /// calibration errs), `VisualOdometry` (ORB features on the floor tracked between
    /// camera frames, fused with the wheels') or `GroundTruth` (the simulator's pose of
    /// the chassis, which the shipped scenes name); the task is still judged on the true
    /// pose.
    pub localization: Localization,
    /// A periodic replan keeps the current path unless the new path's cost (A*'s safety
    /// cost, from the robot to the goal) is lower by more than this fraction of it (as
    /// TEB's `selection_cost_hysteresis`); a replan after DWA found the way blocked always
    /// takes the new path. 0 takes every new path.
    pub replan_hysteresis: f64,
    /// The world grid's fusion of frames: its obstacle threshold and log-odds clamps
    /// (OctoMap's by default). The upper clamp sets how many frames of floor erase an
    /// obstacle the map is sure of (5 at the default `free_probability`).
    pub occupancy: roboloop_control::OccupancyParams,
    /// Recovery from a closed map: when no plan has found a path to the goal for this
    /// long, seconds, the map forgets its obstacles (their cells turn unknown; floor
    /// evidence is kept) and the robot plans again on what it sees from then on, as
    /// nav2's clear-costmap recovery. A learned mask's false obstacles can close every
    /// passage, and a robot standing still sees the same view and never clears them.
    /// Default: none, the robot waits for the map to open.
    pub clear_map_after_secs: Option<f64>,
    /// Risk areas around obstacles.
    pub inflation: roboloop_control::InflationParams,
    /// A* safety weight.
    pub astar: roboloop_control::AStarParams,
    /// Path pruning and smoothing.
    pub smoothing: roboloop_control::SmoothingParams,
    /// Adaptive DWA (its `control_period_secs` is set from `rate_hz`).
    pub dwa: roboloop_control::DwaParams,
}

/// Floor evidence near the camera (see [`NavigationSpec::near_free`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NearFree {
    /// Cells of the bird's-eye view up to this far from the camera's foot, metres.
    pub range_m: f64,
    /// The occupancy probability a cell seen as floor there gets, in
    /// `[free_probability, 0.5]` (0.5: close floor adds nothing).
    pub probability: f32,
}

/// Which pose a rover navigates on (see [`NavigationSpec::localization`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum Localization {
    /// The simulator's pose of the chassis.
    GroundTruth,
    /// The default. Dead reckoning from the wheel encoders (midpoint integration of the
    /// wheel arc lengths), from the start pose.
    #[default]
    Odometry,
    /// ORB features on the floor (oriented FAST-9 corners, steered BRIEF) tracked from
    /// camera frame to camera frame, the planar motion fitted to them and fused with the
    /// wheel odometry's, from the start pose (indoor-segmentation-navigation.txt tracks
    /// ORB key-points across frames).
    VisualOdometry,
}

/// Where a rover's ground homography comes from (see [`NavigationSpec::homography`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum HomographySource {
    /// A checkerboard on the floor, rendered by the robot's camera, its corners fitted.
    #[default]
    Calibrated,
    /// `H = K [r1 r2 t]` from the camera's intrinsics and mount.
    Analytic,
}

impl Default for NavigationSpec {
    fn default() -> Self {
        Self {
            rate_hz: 10.0,
            planner_rate_hz: 2.0,
            map_resolution_m: 0.02,
            view_range_m: 2.0,
            obstacle_range_m: 1.25,
            obstacle_memory_secs: None,
            mask_closing_px: 2,
            mask_fill_holes_px: 0,
            free_probability: 0.35,
            near_free: None,
            occupied_probability: 0.85,
            confident_range_m: 0.6,
            far_occupied_probability: 0.62,
            obstacle_overhang_m: 0.0,
            homography: HomographySource::Calibrated,
            localization: Localization::Odometry,
            replan_hysteresis: 0.25,
            occupancy: roboloop_control::OccupancyParams::default(),
            clear_map_after_secs: None,
            inflation: roboloop_control::InflationParams::default(),
            astar: roboloop_control::AStarParams::default(),
            smoothing: roboloop_control::SmoothingParams::default(),
            dwa: roboloop_control::DwaParams::default(),
        }
    }
}

/// What a robot must do, and what ends its attempt.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskSpec {
    /// The region to reach (the wheeled robot's task).
    #[serde(default)]
    pub goal: Option<GoalSpec>,
    /// Fly this far along the road's centre line (the quadrotor's task), metres.
    #[serde(default)]
    pub follow_road_m: Option<f64>,
    /// Fail when farther than this from the road's centre line, metres (default: half the
    /// road's width).
    #[serde(default)]
    pub max_cross_track_m: Option<f64>,
    /// Failure when not reached by then, seconds (default: the run's duration).
    #[serde(default)]
    pub time_limit_secs: Option<f64>,
    /// Any contact with an obstacle or wall fails the task, the reason naming what was hit
    /// and when (default true: a run succeeds when the robot reaches the goal with no
    /// collision, as the navigation experiments count it). False only counts collisions.
    #[serde(default = "default_true")]
    pub fail_on_collision: bool,
    /// The reward the Python package's environments give for this robot unless the
    /// caller names another (`make(..., reward=...)`); default `Progress`. The command
    /// line ignores it.
    #[serde(default)]
    pub reward: Option<RewardSpec>,
}

/// A task's reward per environment step, for reinforcement learning.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum RewardSpec {
    /// Progress made during the step, metres: the wheeled robot's decrease of its distance
    /// to the goal, the quadrotor's increase of its distance flown along the road (0 for
    /// the arm).
    Progress,
    /// 1 on the step the task succeeds, 0 otherwise.
    Success,
    /// `Progress`, plus `success_bonus` on the step the task succeeds and minus
    /// `failure_penalty` on the step it fails (time running out is not a failure here).
    Shaped {
        /// Added at success.
        success_bonus: f64,
        /// Subtracted at failure.
        failure_penalty: f64,
    },
}

fn default_true() -> bool {
    true
}

impl Default for TaskSpec {
    fn default() -> Self {
        Self {
            goal: None,
            follow_road_m: None,
            max_cross_track_m: None,
            time_limit_secs: None,
            fail_on_collision: true,
            reward: None,
        }
    }
}

/// A disc on the floor.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GoalSpec {
    /// Centre (x, y), metres.
    pub position_m: [f64; 2],
    /// Radius, metres.
    pub radius_m: f64,
}

/// Domain-randomisation ranges, sampled once per run from the seed.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RandomizationSpec {
    /// Obstacles move by up to this much along x and y (uniform), metres.
    pub obstacle_jitter_m: f64,
    /// Obstacles turn by up to this much about z (uniform), degrees.
    pub obstacle_yaw_jitter_deg: f64,
    /// Light intensities are scaled by a factor drawn uniformly from this range
    /// (default [1, 1]: no change).
    pub light_intensity_scale: Option<[f64; 2]>,
    /// Each colour channel of every obstacle moves by up to this much (uniform).
    pub color_jitter: f64,
    /// Camera noise std drawn uniformly from this range, replacing the camera's own.
    pub camera_noise_std: Option<[f64; 2]>,
    /// Camera exposure gain drawn uniformly from this range, replacing the camera's own.
    pub camera_exposure: Option<[f64; 2]>,
    /// Camera brightness offset drawn uniformly from this range, replacing the camera's own.
    pub camera_brightness: Option<[f64; 2]>,
    /// A new road shape for every seed: the road's own `seed` is offset by the run's.
    pub road_shape: bool,
}

/// What a run writes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OutputSpec {
    /// Rows per second in `trace.csv`; must divide the physics rate.
    pub trace_rate_hz: f64,
}

impl Default for OutputSpec {
    fn default() -> Self {
        Self {
            trace_rate_hz: 60.0,
        }
    }
}
