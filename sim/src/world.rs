//! The rapier world and the names, classes and looks of what is in it.
//!
//! [`SimWorld`] owns rapier's [`PhysicsWorld`] plus one [`BodyTag`] per collider (found
//! through the collider's `user_data`), and the kinematic motions of moving obstacles. It
//! is serde-serializable as a whole, so a run can be snapshotted and resumed bit-exactly.
//!
//! Frames: world is Z up, metres. Poses cross this module's boundary as nalgebra
//! `Isometry3<f64>` (`world_from_body`).

use nalgebra::{Isometry3, Vector3};
use rapier3d::prelude::{
    ColliderBuilder, ColliderHandle, PhysicsWorld, RigidBodyBuilder, RigidBodyHandle,
};
use serde::{Deserialize, Serialize};

use crate::appearance::{Appearance, SemanticClass};
use crate::convert::{from_pose, from_vec3, to_pose, to_vec3};
use crate::error::SimError;
use crate::mesh_file::MeshData;
use crate::shapes::ShapeSpec;

/// Contact points closer than this count as touching, metres.
pub const TOUCH_DISTANCE_M: f32 = 1e-3;

/// Solver settings of a world.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PhysicsSettings {
    /// Physics time step, seconds (typically 1/240; 1/500-1/1000 for contact-rich arms).
    pub dt_secs: f64,
    /// Velocity solver iterations per step (rapier's default is 4; 8 gives 0.25 % wheel
    /// odometry error over 10 m).
    pub solver_iterations: usize,
    /// Gravity, m/s^2, world frame.
    pub gravity_mps2: [f64; 3],
    /// Reuse contact manifolds between steps. rapier's default is on; turn it off for
    /// tight-clearance insertion, where a recycled stale normal holds the peg on the rim.
    pub contact_recycling: bool,
    /// Natural frequency of contacts against fixed bodies, Hz (rapier's default is 60).
    /// rapier's soft contacts are as stiff as `m (2 pi f)^2` for the lighter body's mass
    /// `m`: a 60 g peg pressed with 10 N sinks 1.2 mm at 60 Hz, more than a 0.5 mm
    /// clearance; 300 Hz makes that 0.05 mm.
    pub static_contact_hz: f64,
    /// rapier's `length_unit`: the size of the world's typical dynamic object, metres
    /// (rapier's default is 1). rapier scales its contact tolerances by it (prediction
    /// distance, allowed penetration, push-out speed); 0.01 makes them millimetre-sized,
    /// which a peg-in-hole insertion with sub-millimetre clearance needs. It is a setting
    /// of the whole world: every body in it gets the same tolerances.
    pub length_unit_m: f64,
}

impl Default for PhysicsSettings {
    fn default() -> Self {
        Self {
            dt_secs: 1.0 / 240.0,
            solver_iterations: 8,
            gravity_mps2: [0.0, 0.0, -9.81],
            contact_recycling: true,
            static_contact_hz: f64::from(
                rapier3d::prelude::IntegrationParameters::default()
                    .static_contact_softness
                    .natural_frequency,
            ),
            length_unit_m: f64::from(
                rapier3d::prelude::IntegrationParameters::default().length_unit,
            ),
        }
    }
}

/// What a collider is: its name, class and look.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BodyTag {
    /// Unique name, e.g. `rover/chassis` or `box1`.
    pub name: String,
    /// Semantic class for ground-truth labels.
    pub class: SemanticClass,
    /// How it looks.
    pub appearance: Appearance,
    /// The rigid body carrying the collider.
    pub body: RigidBodyHandle,
    /// The collider.
    pub collider: ColliderHandle,
    /// Whether it belongs to a robot (contacts with it are collisions of that robot).
    pub robot: Option<usize>,
}

/// A kinematic motion of an obstacle.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Motion {
    /// Shuttles back and forth between its start position and `to_m` at constant speed.
    Patrol {
        /// The far end of the patrol, world frame, metres.
        to_m: [f64; 3],
        /// Speed along the segment, m/s.
        speed_mps: f64,
    },
}

/// A static or moving object to place in the world.
#[derive(Clone, Debug, PartialEq)]
pub struct StaticObject {
    /// Unique name.
    pub name: String,
    /// The shape.
    pub shape: ShapeSpec,
    /// Loaded mesh for [`ShapeSpec::Mesh`].
    pub mesh: Option<MeshData>,
    /// Pose of the object's centre.
    pub world_from_object: Isometry3<f64>,
    /// How it looks.
    pub appearance: Appearance,
    /// What it is.
    pub class: SemanticClass,
    /// Coulomb friction coefficient.
    pub friction: f64,
    /// `None` for a fixed object.
    pub motion: Option<Motion>,
}

/// A kinematic body following a [`Motion`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct MovingBody {
    body: RigidBodyHandle,
    start: Isometry3<f64>,
    motion: Motion,
}

/// A non-finite value found in the state, with where it was found.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("body '{body}' {quantity} is {value}")]
pub struct Divergence {
    /// The body's name.
    pub body: String,
    /// `position`, `orientation`, `linear velocity` or `angular velocity`.
    pub quantity: &'static str,
    /// `NaN`, `infinite` or what rapier reported.
    pub value: &'static str,
}

/// The rapier world plus the tags that say what each collider is.
#[derive(Serialize, Deserialize)]
pub struct SimWorld {
    /// rapier's bundled sets and pipelines.
    pub physics: PhysicsWorld,
    tags: Vec<BodyTag>,
    moving: Vec<MovingBody>,
    /// A physics step failed (rapier panicked; the default hook printed why): the world
    /// is then stopped and [`SimWorld::check_finite`] reports it.
    #[serde(default)]
    step_failed: bool,
}

impl SimWorld {
    /// An empty world with the given settings.
    pub fn new(settings: &PhysicsSettings) -> Self {
        let mut physics = PhysicsWorld {
            gravity: to_vec3(&Vector3::from(settings.gravity_mps2)),
            ..PhysicsWorld::default()
        };
        let params = &mut physics.integration_parameters;
        params.dt = settings.dt_secs as f32;
        params.num_solver_iterations = settings.solver_iterations;
        params.contact_recycling = settings.contact_recycling;
        params.static_contact_softness.natural_frequency = settings.static_contact_hz as f32;
        params.length_unit = settings.length_unit_m as f32;
        Self {
            physics,
            tags: Vec::new(),
            moving: Vec::new(),
            step_failed: false,
        }
    }

    /// Every collider's tag; a collider's `user_data` is its index here.
    pub fn tags(&self) -> &[BodyTag] {
        &self.tags
    }

    /// The tag of a collider.
    pub fn tag_of(&self, collider: ColliderHandle) -> Option<&BodyTag> {
        let index = self.physics.colliders.get(collider)?.user_data as usize;
        self.tags.get(index)
    }

    /// Inserts a collider on a body and records its tag.
    pub fn insert_tagged(
        &mut self,
        collider: ColliderBuilder,
        body: RigidBodyHandle,
        name: String,
        class: SemanticClass,
        appearance: Appearance,
        robot: Option<usize>,
    ) -> ColliderHandle {
        let index = self.tags.len() as u128;
        let handle = self
            .physics
            .insert_collider(collider.user_data(index), Some(body));
        self.tags.push(BodyTag {
            name,
            class,
            appearance,
            body,
            collider: handle,
            robot,
        });
        handle
    }

    /// Records the tag of a collider that was inserted by other means (for example by the
    /// URDF loader, which inserts its colliders itself) and points its `user_data` at the
    /// tag. Returns `None`, changing nothing, when the collider does not exist or has no
    /// parent body.
    pub fn tag_collider(
        &mut self,
        collider: ColliderHandle,
        name: String,
        class: SemanticClass,
        appearance: Appearance,
        robot: Option<usize>,
    ) -> Option<()> {
        let index = self.tags.len();
        let c = self.physics.colliders.get_mut(collider)?;
        let body = c.parent()?;
        c.user_data = index as u128;
        self.tags.push(BodyTag {
            name,
            class,
            appearance,
            body,
            collider,
            robot,
        });
        Some(())
    }

    /// A flat ground box whose top face is the plane z = 0.
    pub fn add_ground(&mut self, size_m: [f64; 2], appearance: Appearance, friction: f64) {
        let body = self.physics.insert_body(
            RigidBodyBuilder::fixed().translation(rapier3d::math::Vector::new(0.0, 0.0, -0.05)),
        );
        let collider =
            ColliderBuilder::cuboid(0.5 * size_m[0] as f32, 0.5 * size_m[1] as f32, 0.05)
                .friction(friction as f32);
        self.insert_tagged(
            collider,
            body,
            "ground".into(),
            SemanticClass::Floor,
            appearance,
            None,
        );
    }

    /// Places a fixed or kinematic object.
    pub fn add_object(&mut self, object: &StaticObject) -> Result<ColliderHandle, SimError> {
        let builder = match object.motion {
            None => RigidBodyBuilder::fixed(),
            Some(_) => RigidBodyBuilder::kinematic_position_based(),
        };
        let body = self
            .physics
            .insert_body(builder.pose(to_pose(&object.world_from_object)));
        if let Some(motion) = &object.motion {
            self.moving.push(MovingBody {
                body,
                start: object.world_from_object,
                motion: motion.clone(),
            });
        }
        let collider = object
            .shape
            .collider(object.mesh.as_ref())?
            .friction(object.friction as f32);
        Ok(self.insert_tagged(
            collider,
            body,
            object.name.clone(),
            object.class,
            object.appearance,
            None,
        ))
    }

    /// Moves kinematic obstacles to where their motion puts them at `time_secs`; call
    /// before each step with the time at the end of that step.
    pub fn drive_kinematics(&mut self, time_secs: f64) {
        for moving in &self.moving {
            let target = moving.pose_at(time_secs);
            if let Some(body) = self.physics.bodies.get_mut(moving.body) {
                body.set_next_kinematic_position(to_pose(&target));
            }
        }
    }

    /// Advances the physics by one `dt`.
    ///
    /// A state that has gone non-finite can make rapier panic inside the step (a joint
    /// motor clamping against NaN limits, say, when an arm starts inside a wall). The
    /// panic is caught: the world stops stepping and [`SimWorld::check_finite`] reports
    /// the failure, so the run ends by name instead of the process aborting.
    pub fn step(&mut self) {
        if self.step_failed {
            return;
        }
        let physics = &mut self.physics;
        self.step_failed =
            std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| physics.step())).is_err();
    }

    /// Pose of a body, `world_from_body`.
    pub fn body_pose(&self, body: RigidBodyHandle) -> Option<Isometry3<f64>> {
        self.physics
            .bodies
            .get(body)
            .map(|b| from_pose(b.position()))
    }

    /// Linear velocity of a body, m/s.
    pub fn body_linvel(&self, body: RigidBodyHandle) -> Option<Vector3<f64>> {
        self.physics.bodies.get(body).map(|b| from_vec3(b.linvel()))
    }

    /// Angular velocity of a body, rad/s, world frame.
    pub fn body_angvel(&self, body: RigidBodyHandle) -> Option<Vector3<f64>> {
        self.physics.bodies.get(body).map(|b| from_vec3(b.angvel()))
    }

    /// The first non-finite pose or velocity of any tagged body, if any (MuJoCo's
    /// `mj_checkPos`/`mj_checkVel`). rapier 0.36 itself quarantines a body whose state went
    /// non-finite during a step (rolls it back and disables it); such a body is reported
    /// here too, so a run never goes on with a silently frozen body.
    pub fn check_finite(&self) -> Result<(), Divergence> {
        if self.step_failed {
            return Err(Divergence {
                body: "(any)".into(),
                quantity: "state",
                value: "non-finite (rapier's step panicked on it)",
            });
        }
        let quarantined = self.physics.quarantine().bodies();
        if let Some(tag) = self.tags.iter().find(|t| quarantined.contains(&t.body)) {
            return Err(Divergence {
                body: tag.name.clone(),
                quantity: "pose or velocity",
                value: "non-finite (rapier quarantined the body)",
            });
        }
        for tag in &self.tags {
            let Some(body) = self.physics.bodies.get(tag.body) else {
                continue;
            };
            let pose = body.position();
            let checks: [(&'static str, bool, bool); 4] = [
                (
                    "position",
                    pose.translation.is_nan(),
                    pose.translation.is_finite(),
                ),
                (
                    "orientation",
                    pose.rotation.is_nan(),
                    pose.rotation.is_finite(),
                ),
                (
                    "linear velocity",
                    body.linvel().is_nan(),
                    body.linvel().is_finite(),
                ),
                (
                    "angular velocity",
                    body.angvel().is_nan(),
                    body.angvel().is_finite(),
                ),
            ];
            for (quantity, nan, finite) in checks {
                if !finite {
                    return Err(Divergence {
                        body: tag.name.clone(),
                        quantity,
                        value: if nan { "NaN" } else { "infinite" },
                    });
                }
            }
        }
        Ok(())
    }

    /// Tags of the colliders touching `collider`: among the pairs the narrow phase holds
    /// active contacts for, those whose exact distance (a parry query on the current poses)
    /// is below [`TOUCH_DISTANCE_M`]. The manifolds' own contact distances are not used:
    /// rapier keeps speculative contacts up to its prediction distance apart, and with
    /// contact recycling on their distances can be stale by centimetres.
    pub fn touching(&self, collider: ColliderHandle) -> impl Iterator<Item = &BodyTag> {
        let colliders = &self.physics.colliders;
        self.physics
            .contact_pairs_with(collider)
            .filter(|pair| pair.has_any_active_contact())
            .filter(move |pair| {
                let (Some(a), Some(b)) =
                    (colliders.get(pair.collider1), colliders.get(pair.collider2))
                else {
                    return false;
                };
                rapier3d::parry::query::distance(a.position(), a.shape(), b.position(), b.shape())
                    .is_ok_and(|d| d.distance < TOUCH_DISTANCE_M)
            })
            .filter_map(move |pair| {
                let other = if pair.collider1 == collider {
                    pair.collider2
                } else {
                    pair.collider1
                };
                self.tag_of(other)
            })
    }

    /// The smallest exact distance from `collider` to any tagged collider that `counts`,
    /// metres (`None` when nothing counts). Ground truth for clearance metrics.
    pub fn min_distance(
        &self,
        collider: ColliderHandle,
        counts: impl Fn(&BodyTag) -> bool,
    ) -> Option<f64> {
        let a = self.physics.colliders.get(collider)?;
        self.tags
            .iter()
            .filter(|t| t.collider != collider && counts(t))
            .filter_map(|t| {
                let b = self.physics.colliders.get(t.collider)?;
                rapier3d::parry::query::distance(a.position(), a.shape(), b.position(), b.shape())
                    .ok()
                    .map(|d| f64::from(d.distance))
            })
            .min_by(f64::total_cmp)
    }

    /// Distance from `point` (world frame, metres) to the nearest collider whose tag
    /// `counts`, 0 inside one; `None` when none counts.
    pub fn point_clearance(
        &self,
        point: nalgebra::Point3<f64>,
        counts: impl Fn(&BodyTag) -> bool,
    ) -> Option<f64> {
        let p = rapier3d::math::Vector::new(point.x as f32, point.y as f32, point.z as f32);
        self.tags
            .iter()
            .filter(|t| counts(t))
            .filter_map(|t| {
                let c = self.physics.colliders.get(t.collider)?;
                Some(f64::from(c.shape().distance_to_point(
                    c.position(),
                    p,
                    true,
                )))
            })
            .min_by(f64::total_cmp)
    }

    /// A [`ClearanceProbe`] over the colliders whose tag `counts` and whose bounds come
    /// within `radius` of the rectangle `[min, max]` (world x, y, metres).
    pub fn clearance_probe(
        &self,
        min: [f64; 2],
        max: [f64; 2],
        radius: f64,
        counts: impl Fn(&BodyTag) -> bool,
    ) -> ClearanceProbe<'_> {
        let (nx, ny) = (PROBE_BUCKETS, PROBE_BUCKETS);
        let size = [
            ((max[0] - min[0]) / nx as f64).max(1e-6),
            ((max[1] - min[1]) / ny as f64).max(1e-6),
        ];
        let mut probe = ClearanceProbe {
            min,
            size,
            buckets: vec![Vec::new(); nx * ny],
            colliders: Vec::new(),
        };
        for t in self.tags.iter().filter(|t| counts(t)) {
            let Some(c) = self.physics.colliders.get(t.collider) else {
                continue;
            };
            let b = c.compute_aabb();
            let lo = [f64::from(b.mins.x) - radius, f64::from(b.mins.y) - radius];
            let hi = [f64::from(b.maxs.x) + radius, f64::from(b.maxs.y) + radius];
            if hi[0] < min[0] || hi[1] < min[1] || lo[0] > max[0] || lo[1] > max[1] {
                continue;
            }
            let k = probe.colliders.len();
            probe.colliders.push(c);
            let (i0, j0) = probe.bucket(lo);
            let (i1, j1) = probe.bucket(hi);
            for j in j0..=j1 {
                for i in i0..=i1 {
                    probe.buckets[j * nx + i].push(k);
                }
            }
        }
        probe
    }

    /// A byte snapshot of the whole world.
    pub fn snapshot(&self) -> Result<Vec<u8>, SimError> {
        bincode::serde::encode_to_vec(self, bincode::config::standard())
            .map_err(|e| SimError::Snapshot(e.to_string()))
    }

    /// Restores a world from [`SimWorld::snapshot`] bytes.
    pub fn restore(bytes: &[u8]) -> Result<Self, SimError> {
        bincode::serde::decode_from_slice(bytes, bincode::config::standard())
            .map(|(world, _)| world)
            .map_err(|e| SimError::Snapshot(e.to_string()))
    }
}

impl MovingBody {
    fn pose_at(&self, time_secs: f64) -> Isometry3<f64> {
        match &self.motion {
            Motion::Patrol { to_m, speed_mps } => {
                let from = self.start.translation.vector;
                let delta = Vector3::from(*to_m) - from;
                let length = delta.norm();
                if length <= 0.0 || *speed_mps <= 0.0 {
                    return self.start;
                }
                // Triangle wave in [0, 1]: out and back.
                let phase = (time_secs * speed_mps / length).rem_euclid(2.0);
                let s = if phase <= 1.0 { phase } else { 2.0 - phase };
                let mut pose = self.start;
                pose.translation.vector = from + delta * s;
                pose
            }
        }
    }
}

/// Buckets per side of a [`ClearanceProbe`].
const PROBE_BUCKETS: usize = 128;

/// Point clearance queries over a fixed set of colliders, bucketed on a uniform grid in
/// (x, y) so that a query looks only at the colliders near it (a map of 10^5 cells over a
/// road of thousands of painted dashes stays fast).
pub struct ClearanceProbe<'a> {
    min: [f64; 2],
    size: [f64; 2],
    /// Per bucket (row-major), indices into `colliders`.
    buckets: Vec<Vec<usize>>,
    colliders: Vec<&'a rapier3d::geometry::Collider>,
}

impl ClearanceProbe<'_> {
    fn bucket(&self, p: [f64; 2]) -> (usize, usize) {
        let cell = |k: usize| {
            let v = ((p[k] - self.min[k]) / self.size[k]).floor();
            v.clamp(0.0, (PROBE_BUCKETS - 1) as f64) as usize
        };
        (cell(0), cell(1))
    }

    /// Whether a collider of the probe lies within `radius` of `point` (world frame,
    /// metres); `radius` is at most the one the probe was made with.
    pub fn within(&self, point: nalgebra::Point3<f64>, radius: f64) -> bool {
        let (i, j) = self.bucket([point.x, point.y]);
        let p = rapier3d::math::Vector::new(point.x as f32, point.y as f32, point.z as f32);
        self.buckets[j * PROBE_BUCKETS + i].iter().any(|&k| {
            let c = self.colliders[k];
            f64::from(c.shape().distance_to_point(c.position(), p, true)) <= radius
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ball_world() -> (SimWorld, RigidBodyHandle) {
        let mut world = SimWorld::new(&PhysicsSettings::default());
        world.add_ground([4.0, 4.0], Appearance::default(), 0.8);
        let body = world.physics.insert_body(
            RigidBodyBuilder::dynamic().translation(rapier3d::math::Vector::new(0.0, 0.0, 0.5)),
        );
        world.insert_tagged(
            ColliderBuilder::ball(0.1),
            body,
            "ball".into(),
            SemanticClass::Obstacle,
            Appearance::default(),
            None,
        );
        (world, body)
    }

    #[test]
    fn a_ball_falls_and_rests_on_the_ground() {
        let (mut world, ball) = ball_world();
        for _ in 0..480 {
            world.step();
        }
        let z = world.body_pose(ball).map(|p| p.translation.z);
        assert!(matches!(z, Some(z) if (z - 0.1).abs() < 0.01), "{z:?}");
        let touching: Vec<_> = world
            .touching(world.tags()[1].collider)
            .map(|t| t.name.clone())
            .collect();
        assert_eq!(touching, vec!["ground".to_string()]);
    }

    #[test]
    fn nan_velocity_is_reported_by_name() {
        let (mut world, ball) = ball_world();
        if let Some(b) = world.physics.bodies.get_mut(ball) {
            b.set_linvel(rapier3d::math::Vector::new(f32::NAN, 0.0, 0.0), true);
        }
        let err = world
            .check_finite()
            .expect_err("NaN must be found before the step");
        assert_eq!((err.body.as_str(), err.value), ("ball", "NaN"));
        world.step();
        let err = world
            .check_finite()
            .expect_err("quarantine must be reported");
        assert_eq!(err.body, "ball");
    }

    #[test]
    fn snapshot_restore_continues_identically() {
        let (mut world, ball) = ball_world();
        for _ in 0..50 {
            world.step();
        }
        let bytes = world.snapshot().expect("snapshot");
        let mut copy = SimWorld::restore(&bytes).expect("restore");
        for _ in 0..100 {
            world.step();
            copy.step();
        }
        let a = world.physics.bodies[ball].position().translation;
        let b = copy.physics.bodies[ball].position().translation;
        assert_eq!(
            a.to_array().map(f32::to_bits),
            b.to_array().map(f32::to_bits)
        );
    }

    #[test]
    fn patrol_goes_out_and_back() {
        let moving = MovingBody {
            body: RigidBodyHandle::invalid(),
            start: Isometry3::translation(0.0, 0.0, 0.0),
            motion: Motion::Patrol {
                to_m: [2.0, 0.0, 0.0],
                speed_mps: 1.0,
            },
        };
        assert!((moving.pose_at(1.0).translation.x - 1.0).abs() < 1e-12);
        assert!((moving.pose_at(3.0).translation.x - 1.0).abs() < 1e-12);
        assert!((moving.pose_at(4.0).translation.x).abs() < 1e-12);
    }
}
