//! Procedural worlds: a scenario whose `generator` is set is a template, and every seed
//! makes a new world from it when the scenario is compiled (`roboloop generate SCENE --seed
//! S` writes the concrete scenario one seed gives).
//!
//! - [`Generator::Rooms`] ([`rooms`]): indoor layouts (rectangular rooms, L-shapes,
//!   corridors with side openings, T-junctions), obstacles from a library (boxes,
//!   cylinders, balls, capsules, thin poles, low steps, tables and chairs on legs, meshes),
//!   rugs that are floor, materials over every procedural texture and the whole colour
//!   range, 1-3 lights of 2700-6500 K, a jittered camera, and each wheeled robot's start
//!   and goal with a collision-free path between them.
//! - [`Generator::Roads`] ([`roads`]): the quadrotor's road (width, curves, asphalt,
//!   concrete or dirt, painted or not), grass or soil beside it, lights, camera jitter.
//!
//! The distributions and their ranges are in `docs/generator.md`. Expansion is a pure
//! function of the template and the seed: each part draws from its own named stream
//! (`rng::stream(seed, "generator/...")`), so the same seed gives the same world byte for
//! byte, and a change to one part's draws never moves another's.
//!
//! Seeds are split into blocks ([`Split`]): training data comes from the train block,
//! every choice is made on the validation block, and the test block is reserved for the
//! reported results (`docs/protocol.md`).

use std::ops::Range;

use serde::{Deserialize, Serialize};

use crate::error::{Error, ScenarioError};
use crate::scenario::Scenario;

mod colour;
mod layout;
mod library;
mod looks;
pub mod roads;
pub mod rooms;

pub use looks::CameraJitter;
pub use roads::RoadsSpec;
pub use rooms::RoomsSpec;

/// A world generator (a scenario's `generator:`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Generator {
    /// Indoor rooms for the wheeled robot.
    Rooms(RoomsSpec),
    /// Roads for the quadrotor.
    Roads(RoadsSpec),
}

/// The block a generator seed belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Split {
    /// Training data.
    Train,
    /// Every choice: recipe, epochs, training seed, thresholds.
    Validation,
    /// Reserved: reported once per shipped model, never used to choose anything.
    Test,
    /// Outside the three blocks (examples, the hand-made scenes' own seeds).
    Unassigned,
}

impl Split {
    /// Seeds of the train block.
    pub const TRAIN: Range<u64> = 0..1_000_000;
    /// Seeds of the validation block.
    pub const VALIDATION: Range<u64> = 1_000_000..1_100_000;
    /// Seeds of the reserved test block.
    pub const TEST: Range<u64> = 9_000_000..9_100_000;

    /// The block of `seed`.
    pub fn of(seed: u64) -> Self {
        if Self::TRAIN.contains(&seed) {
            Split::Train
        } else if Self::VALIDATION.contains(&seed) {
            Split::Validation
        } else if Self::TEST.contains(&seed) {
            Split::Test
        } else {
            Split::Unassigned
        }
    }

    /// The block's seeds (empty for `Unassigned`).
    pub fn seeds(self) -> Range<u64> {
        match self {
            Split::Train => Self::TRAIN,
            Split::Validation => Self::VALIDATION,
            Split::Test => Self::TEST,
            Split::Unassigned => 0..0,
        }
    }

    /// The name in dataset manifests.
    pub fn name(self) -> &'static str {
        match self {
            Split::Train => "train",
            Split::Validation => "val",
            Split::Test => "test",
            Split::Unassigned => "unassigned",
        }
    }
}

/// The concrete scenario that `template` (with a generator) gives for its seed: the
/// generator's world, lights and robot placements filled in, the generator removed, and
/// the result validated. A scenario without a generator comes back unchanged.
pub fn expand(template: &Scenario, file: &std::path::Path) -> Result<Scenario, Error> {
    let Some(generator) = &template.generator else {
        return Ok(template.clone());
    };
    let mut out = template.clone();
    out.generator = None;
    match generator {
        Generator::Rooms(spec) => rooms::generate(spec, &mut out),
        Generator::Roads(spec) => roads::generate(spec, &mut out),
    }
    .map_err(|message| {
        Error::Scenario(vec![ScenarioError {
            file: file.to_path_buf(),
            line_col: None,
            field: Some("generator".into()),
            message,
        }])
    })?;
    let problems =
        crate::scenario::validate::validate(&out, &crate::scenario::load::asset_base(file));
    if let Some(p) = problems.into_iter().next() {
        return Err(Error::Scenario(vec![ScenarioError {
            file: file.to_path_buf(),
            line_col: None,
            field: Some(p.field),
            message: format!(
                "{} (in the world generated for seed {})",
                p.message, template.seed
            ),
        }]));
    }
    Ok(out)
}

/// `Ok` when `r` is an ordered, finite range within `[lo, hi]`; else the message for the
/// generator field `field`.
fn ordered_range(field: &str, r: [f64; 2], lo: f64, hi: f64) -> Result<(), String> {
    if r[0] <= r[1] && r[0] >= lo && r[1] <= hi && r.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(format!(
            "{field}: {r:?} must be an ordered range within [{lo}, {hi}]"
        ))
    }
}

/// The scenario as RON text, as `roboloop generate` writes it.
pub fn to_ron(scenario: &Scenario) -> Result<String, Error> {
    let config = ron::ser::PrettyConfig::new()
        .depth_limit(6)
        .struct_names(false)
        .separate_tuple_members(false);
    crate::scenario::load::ron_options()
        .to_string_pretty(scenario, config)
        .map_err(|e| Error::Unsupported(format!("cannot write the scenario as RON: {e}")))
}

#[cfg(test)]
mod tests {
    use super::Split;

    #[test]
    fn the_blocks_are_disjoint_and_named() {
        let blocks = [Split::Train, Split::Validation, Split::Test];
        for (i, a) in blocks.iter().enumerate() {
            let r = a.seeds();
            assert!(!r.is_empty());
            assert_eq!(Split::of(r.start), *a);
            assert_eq!(Split::of(r.end - 1), *a);
            for b in &blocks[i + 1..] {
                let s = b.seeds();
                assert!(
                    r.end <= s.start || s.end <= r.start,
                    "{a:?} and {b:?} overlap"
                );
            }
        }
        assert_eq!(Split::of(Split::VALIDATION.end), Split::Unassigned);
        assert_eq!(Split::of(u64::MAX), Split::Unassigned);
    }
}
