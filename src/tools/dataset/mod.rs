//! `roboloop dataset`: rendered training data for the segmentation models.
//!
//! Each scenario is run closed loop (on its labels) over consecutive seeds; every
//! `every`-th camera frame is written as an RGB PNG and a label PNG (255 where the robot's
//! positive classes are, 0 elsewhere), until `frames` pairs exist. Beyond the scenario's own
//! randomisation each run draws, from its seed, the floor's texture and colours, the
//! obstacles' colours, the lighting, the camera's noise and exposure, and the robot's start
//! pose: domain randomisation as in the seeds.
//!
//! The split is by run, 9:1 as in the seeds (every tenth run is validation), so that
//! near-identical consecutive frames never straddle it. `manifest.json` lists every pair
//! with its scenario, seed, time and split; it is written atomically at the end.

use std::path::{Path, PathBuf};

use rand::Rng;
use roboloop_sim::TextureKind;
use roboloop_sim::render::BackendChoice;
use serde::{Deserialize, Serialize};

use crate::each_kind;
use crate::engine::model::compile;
use crate::engine::rig::SensorRig;
use crate::engine::state::RunState;
use crate::engine::tick::{StageTimers, tick};
use crate::error::Error;
use crate::outputs::report::write_atomic;
use crate::rng::stream;
use crate::robots::{CameraOutput, Robot};
use crate::scenario;
use crate::scenario::generate::Split;

mod load;
mod randomize;
#[cfg(test)]
mod tests;
pub use load::{LoadedDataset, load};
pub use randomize::WIDE_TEXTURES;
use randomize::{composite_background, randomize, widen_colours};

/// The manifest's format version.
pub const MANIFEST_VERSION: u32 = 1;

/// How to make a dataset.
#[derive(Clone, Debug)]
pub struct DatasetOptions {
    /// Pairs to write.
    pub frames: usize,
    /// Keep every this many camera frames of a run.
    pub every: u64,
    /// Pairs per run at most (then the next seed).
    pub frames_per_run: usize,
    /// No pair before this simulated time, seconds (skips a take-off, say).
    pub start_secs: f64,
    /// First seed; runs use `seed, seed + 1, ...`, cycling through the scenarios.
    pub seed: u64,
    /// Extra domain randomisation on top of each scenario's own.
    pub randomize: bool,
    /// Floor textures drawn from when randomising.
    pub floor_textures: Vec<TextureKind>,
    /// Probability that a frame's background (every pixel outside the positive classes)
    /// is replaced by a random procedural background (peg-in-hole-segmentation.txt,
    /// Algorithm 1: the workpiece composited onto random backgrounds). 0: never.
    pub composite: f64,
    /// Probability, per obstacle and wall and run, that its albedo is drawn from the whole
    /// colour cube (half of those times close to the floor's colour) and its texture from
    /// [`WIDE_TEXTURES`] plus the floor set: colour alone then cannot tell an obstacle
    /// from the floor, so a model has to learn the shading and geometry cues. 0: never
    /// (the draws of every other randomisation are the same either way).
    pub wide_colours: f64,
    /// Render backend.
    pub backend: BackendChoice,
    /// `--set PATH=VALUE` assignments applied to every scenario before its runs.
    pub sets: Vec<(String, String)>,
    /// Generated scenarios only: take the worlds from the reserved test block (the pairs
    /// that score a shipped model once; never train or choose on them).
    pub test_block: bool,
    /// Drive with the scenario's own perception rather than the labels (the pairs are
    /// labelled by the renderer either way).
    pub keep_perception: bool,
    /// Keep only the runs that end in failure, and of each only the due frames of its
    /// last this many simulated seconds (at most `frames_per_run`, the latest): the frames
    /// just before a collision. `None`: every run, from its start.
    pub before_failure_secs: Option<f64>,
}

/// With [`DatasetOptions::before_failure_secs`], the runs in a row that may end without a
/// failure before `generate` gives up.
const MAX_RUNS_WITHOUT_FAILURE: usize = 2000;

impl Default for DatasetOptions {
    fn default() -> Self {
        Self {
            frames: 1000,
            every: 12,
            frames_per_run: 20,
            start_secs: 0.0,
            seed: 0,
            randomize: true,
            floor_textures: vec![
                TextureKind::FloorTiles,
                TextureKind::Plain,
                TextureKind::Wood,
                TextureKind::Soil,
            ],
            backend: BackendChoice::Auto,
            composite: 0.0,
            wide_colours: 0.0,
            sets: Vec::new(),
            test_block: false,
            keep_perception: false,
            before_failure_secs: None,
        }
    }
}

/// One pair in the manifest.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ManifestEntry {
    /// RGB image, relative to the dataset directory.
    pub image: String,
    /// Label image (0 / 255), relative to the dataset directory.
    pub label: String,
    /// The scenario file it was rendered from.
    pub scenario: String,
    /// The run's seed.
    pub seed: u64,
    /// Simulated time of the frame, seconds.
    pub time_secs: f64,
    /// `train` or `val`.
    pub split: String,
}

/// `manifest.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// [`MANIFEST_VERSION`].
    pub version: u32,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Class ids labelled positive.
    pub positive_classes: Vec<u8>,
    /// The pairs.
    pub frames: Vec<ManifestEntry>,
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> Error + '_ {
    move |source| Error::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Writes a dataset into `out_dir` (`images/`, `labels/`, `manifest.json`).
pub fn generate(
    scenes: &[PathBuf],
    options: &DatasetOptions,
    out_dir: &Path,
    mut progress: impl FnMut(usize),
) -> Result<Manifest, Error> {
    if scenes.is_empty() {
        return Err(Error::Unsupported("dataset: no scenario given".into()));
    }
    if options.every == 0 || options.frames_per_run == 0 {
        return Err(Error::Unsupported(
            "dataset: --every and --frames-per-run must be at least 1".into(),
        ));
    }
    for sub in ["images", "labels"] {
        let d = out_dir.join(sub);
        std::fs::create_dir_all(&d).map_err(io(&d))?;
    }
    // Generated scenarios take their seeds from the protocol's blocks.
    let generated = scenes
        .iter()
        .map(|s| scenario::load(s).map(|s| s.generator.is_some()))
        .collect::<Result<Vec<_>, _>>()?;
    let mut manifest: Option<Manifest> = None;
    let mut frames = Vec::new();
    let mut run = 0u64;
    let mut empty_runs = 0;
    while frames.len() < options.frames {
        let scene = &scenes[run as usize % scenes.len()];
        let generated = generated
            .get(run as usize % scenes.len())
            .copied()
            .unwrap_or(false);
        let (seed, split) = run_seed(run, options, generated);
        let before = frames.len();
        render_run(
            scene,
            seed,
            split,
            options,
            out_dir,
            &mut manifest,
            &mut frames,
        )
        .map_err(|e| match e {
            // A scenario's own error already names its file and field.
            Error::Scenario(_) => e,
            e => Error::Unsupported(format!(
                "dataset: {} with seed {seed}: {e}",
                scene.display()
            )),
        })?;
        if frames.len() == before {
            empty_runs += 1;
            if options.before_failure_secs.is_some() {
                if empty_runs >= MAX_RUNS_WITHOUT_FAILURE {
                    return Err(Error::Unsupported(format!(
                        "dataset: {empty_runs} runs in a row ended without a failure \
                         (--before-failure keeps only failed runs)"
                    )));
                }
            } else if empty_runs >= scenes.len() * 3 {
                return Err(Error::Unsupported(format!(
                    "dataset: {} runs in a row produced no frame (does every scenario have \
                     a camera?)",
                    empty_runs
                )));
            }
        } else {
            empty_runs = 0;
        }
        progress(frames.len());
        run += 1;
    }
    let mut manifest = manifest.ok_or_else(|| Error::Unsupported("dataset: no frame".into()))?;
    manifest.frames = frames;
    let path = out_dir.join("manifest.json");
    let json = serde_json::to_vec_pretty(&manifest).map_err(|e| Error::Io {
        path: path.clone(),
        source: e.into(),
    })?;
    write_atomic(&path, &json)?;
    Ok(manifest)
}

/// The seed and split of run `run`. A hand-made scenario's runs take consecutive seeds
/// from `options.seed`, every tenth run validation. A generated scenario's seeds come
/// from the protocol's blocks (`docs/protocol.md`): with `options.test_block`, run `r` is
/// world `TEST.start + seed + r` (split "test"); otherwise every tenth run is world
/// `VALIDATION.start + seed + r / 10` ("val") and the others consecutive worlds of the
/// train block from `seed` ("train").
fn run_seed(run: u64, options: &DatasetOptions, generated: bool) -> (u64, &'static str) {
    if !generated {
        let split = if run % 10 == 9 { "val" } else { "train" };
        return (options.seed + run, split);
    }
    if options.test_block {
        return (Split::TEST.start + options.seed + run, Split::Test.name());
    }
    if run % 10 == 9 {
        (
            Split::VALIDATION.start + options.seed + run / 10,
            Split::Validation.name(),
        )
    } else {
        (
            Split::TRAIN.start + options.seed + run - run / 10,
            Split::Train.name(),
        )
    }
}

fn render_run(
    scene: &Path,
    seed: u64,
    split: &str,
    options: &DatasetOptions,
    out_dir: &Path,
    manifest: &mut Option<Manifest>,
    frames: &mut Vec<ManifestEntry>,
) -> Result<(), Error> {
    let mut sc = scenario::overrides::apply(&scenario::load(scene)?, &options.sets, scene)?;
    sc.seed = seed;
    if options.randomize {
        randomize(&mut sc, seed, options);
        widen_colours(&mut sc, seed, options);
    }
    if !options.keep_perception {
        for r in &mut sc.robots {
            // The runs drive on the labels, whatever the scenario runs on.
            r.perception = scenario::PerceptionSpec::GroundTruth;
        }
    }
    let model = compile(sc, scene)?;
    let mut state = RunState::initial(&model)?;
    let Some(mut rig) = SensorRig::new(&model, &state, options.backend)? else {
        return Ok(());
    };
    let mut timers = StageTimers::default();
    let mut taken = 0;
    let mut rgb = Vec::new();
    let mut label = Vec::new();
    let mut composite_rng = stream(seed, "dataset/composite");
    let mut seen = vec![0u64; model.robots.len()];
    let first = frames.len();
    // Keeping only a failed run's end, the run's frames are all written first and
    // trimmed when it ends.
    let per_run_cap = if options.before_failure_secs.is_some() {
        usize::MAX
    } else {
        options.frames_per_run
    };
    loop {
        let n = state.step;
        let ending = tick(&model, &mut state, Some(&mut rig), &mut timers);
        // A new frame of a camera counts, every `options.every`-th of a camera that
        // shoots at its rate; every frame of one that shoots on demand (the arm's scan).
        for ((r, x), seen) in model.robots.iter().zip(&rig.scratch).zip(&mut seen) {
            let Some(out) = x.as_ref().and_then(|x| x.camera_output()) else {
                continue;
            };
            let name = r.name();
            let positive_classes = each_kind!(model r, |m| m.positive_classes());
            let every = if each_kind!(model r, |m| m.camera_on_demand()) {
                1
            } else {
                options.every
            };
            let due = out.frames > *seen && (out.frames - 1).is_multiple_of(every);
            *seen = out.frames;
            if !due || (n as f64) * model.dt_secs < options.start_secs {
                continue;
            }
            agree(manifest, &out.frame, positive_classes, scene, name)?;
            let (image, label_file) = write_pair(
                out,
                frames.len(),
                options,
                &mut composite_rng,
                (&mut rgb, &mut label),
                out_dir,
            )?;
            frames.push(ManifestEntry {
                image,
                label: label_file,
                scenario: scene.display().to_string(),
                seed,
                time_secs: n as f64 * model.dt_secs,
                split: split.into(),
            });
            taken += 1;
        }
        if let (Some(ending), Some(secs)) = (&ending, options.before_failure_secs) {
            let end_secs = n as f64 * model.dt_secs;
            let keep = ending.outcome == crate::robots::Outcome::Failure;
            return keep_run_end(frames, first, keep, end_secs - secs, options, out_dir);
        }
        let full = options.before_failure_secs.is_none() && frames.len() >= options.frames;
        if ending.is_some() || taken >= per_run_cap || full {
            return Ok(());
        }
    }
}

/// Of the pairs a run wrote (`frames[first..]`), keeps those from `from_secs` on when
/// `keep` (the latest `frames_per_run`, within the dataset's `frames`), renumbered to
/// follow `frames[..first]`, and deletes the others' files.
fn keep_run_end(
    frames: &mut Vec<ManifestEntry>,
    first: usize,
    keep: bool,
    from_secs: f64,
    options: &DatasetOptions,
    out_dir: &Path,
) -> Result<(), Error> {
    let run: Vec<ManifestEntry> = frames.drain(first..).collect();
    let room = options
        .frames
        .saturating_sub(first)
        .min(options.frames_per_run);
    let kept: Vec<bool> = if keep {
        let late = run.iter().filter(|f| f.time_secs >= from_secs).count();
        let skip = run.len() - late.min(room);
        (0..run.len()).map(|i| i >= skip).collect()
    } else {
        vec![false; run.len()]
    };
    let remove = |path: &Path| std::fs::remove_file(path).map_err(io(path));
    for (entry, keep) in run.into_iter().zip(kept) {
        if !keep {
            remove(&out_dir.join(&entry.image))?;
            remove(&out_dir.join(&entry.label))?;
            continue;
        }
        let k = frames.len();
        let image = format!("images/{k:06}.png");
        let label = format!("labels/{k:06}.png");
        for (from, to) in [(&entry.image, &image), (&entry.label, &label)] {
            if from != to {
                let target = out_dir.join(to);
                std::fs::rename(out_dir.join(from), &target).map_err(io(&target))?;
            }
        }
        frames.push(ManifestEntry {
            image,
            label,
            ..entry
        });
    }
    Ok(())
}

/// Starts the manifest from the first frame, or checks that `frame`'s size and
/// `positive_classes` agree with it.
fn agree(
    manifest: &mut Option<Manifest>,
    frame: &roboloop_sim::render::Frame,
    positive_classes: &[u8],
    scene: &Path,
    robot: &str,
) -> Result<(), Error> {
    let m = manifest.get_or_insert_with(|| Manifest {
        version: MANIFEST_VERSION,
        width: frame.width,
        height: frame.height,
        positive_classes: positive_classes.to_vec(),
        frames: Vec::new(),
    });
    if (m.width, m.height) != (frame.width, frame.height) || m.positive_classes != *positive_classes
    {
        return Err(Error::Unsupported(format!(
            "dataset: {}: robot '{robot}' has a {}x{} camera labelling classes {:?}, but \
             the dataset is {}x{} with classes {:?}; every camera must agree",
            scene.display(),
            frame.width,
            frame.height,
            positive_classes,
            m.width,
            m.height,
            m.positive_classes
        )));
    }
    Ok(())
}

/// Writes pair `k` of `out` (its colour, composited onto a background with the options'
/// probability, and its labels) into `out_dir`; returns the image's and the label's file
/// names. `buffers` are reused between pairs.
fn write_pair(
    out: &CameraOutput,
    k: usize,
    options: &DatasetOptions,
    composite_rng: &mut impl Rng,
    buffers: (&mut Vec<u8>, &mut Vec<u8>),
    out_dir: &Path,
) -> Result<(String, String), Error> {
    let (rgb, label) = buffers;
    let f = &out.frame;
    let image = format!("images/{k:06}.png");
    let label_file = format!("labels/{k:06}.png");
    rgb.clear();
    for px in f.color_rgba.chunks_exact(4) {
        rgb.extend_from_slice(&px[..3]);
    }
    if options.composite > 0.0 && composite_rng.random::<f64>() < options.composite {
        composite_background(rgb, &out.truth.data, f.width, composite_rng);
    }
    label.clear();
    label.extend(
        out.truth
            .data
            .iter()
            .map(|&v| if v != 0 { 255u8 } else { 0 }),
    );
    save_png(&out_dir.join(&image), f.width, f.height, rgb, true)?;
    save_png(&out_dir.join(&label_file), f.width, f.height, label, false)?;
    Ok((image, label_file))
}

fn save_png(path: &Path, width: u32, height: u32, data: &[u8], rgb: bool) -> Result<(), Error> {
    let color = if rgb {
        image::ExtendedColorType::Rgb8
    } else {
        image::ExtendedColorType::L8
    };
    image::save_buffer(path, data, width, height, color).map_err(|e| Error::Io {
        path: path.to_path_buf(),
        source: std::io::Error::other(e),
    })
}
