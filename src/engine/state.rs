//! Everything that changes during a run, in one value (MuJoCo's `mjData`, Drake's
//! `Context`): the physics world, the step counter, and each robot's state (its sensor,
//! controller and actuator state and its running metrics; [`crate::robots`]).
//!
//! A [`RunState`] can be snapshotted to bytes and restored; the continuation is
//! bit-identical (a test checks it).

use roboloop_sim::SimWorld;
use serde::{Deserialize, Serialize};

use crate::engine::model::Model;
use crate::error::Error;
use crate::robots::RobotState;

/// The mutable state of a run.
#[derive(Serialize, Deserialize)]
pub struct RunState {
    /// The rapier world and its tags.
    pub world: SimWorld,
    /// Physics steps taken; simulated time is `step * dt`.
    pub step: u64,
    /// One entry per robot of the model, in its order.
    pub robots: Vec<RobotState>,
}

impl RunState {
    /// The state at t = 0: the world built and every robot at rest at its start.
    pub fn initial(model: &Model) -> Result<Self, Error> {
        let mut world = SimWorld::new(&model.physics);
        if let Some((sx, sy, appearance, friction)) = model.ground {
            world.add_ground([sx, sy], appearance, friction);
        }
        for object in &model.objects {
            world.add_object(object)?;
        }
        let robots = model
            .robots
            .iter()
            .enumerate()
            .map(|(i, r)| {
                r.spawn(&mut world, i, model.scenario.seed)
                    .map_err(|e| locate_robot_error(model, r.name(), e))
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Self {
            world,
            step: 0,
            robots,
        })
    }

    /// Simulated time, seconds.
    pub fn time_secs(&self, model: &Model) -> f64 {
        self.step as f64 * model.dt_secs
    }

    /// The whole state as bytes.
    pub fn snapshot(&self) -> Result<Vec<u8>, Error> {
        bincode::serde::encode_to_vec(self, bincode::config::standard())
            .map_err(|e| Error::Snapshot(e.to_string()))
    }

    /// A state from [`RunState::snapshot`] bytes.
    pub fn restore(bytes: &[u8]) -> Result<Self, Error> {
        bincode::serde::decode_from_slice(bytes, bincode::config::standard())
            .map(|(state, _)| state)
            .map_err(|e| Error::Snapshot(e.to_string()))
    }
}

/// A robot's spawn error, located at the robot's entry in the scenario file.
fn locate_robot_error(model: &Model, name: &str, e: Error) -> Error {
    let Some(i) = model.scenario.robots.iter().position(|r| r.name == name) else {
        return e;
    };
    crate::scenario::load::located(&model.source, format!("robots[{i}]"), e.to_string()).into()
}
