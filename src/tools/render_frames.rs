//! `roboloop render`: run a scenario and write each camera's first frames as PNGs
//! (colour, labels as a colour map, depth as a grey ramp, and with a model in the loop its
//! mask against the labels').

use std::path::{Path, PathBuf};

use roboloop_sim::render::{BackendChoice, png};

use crate::engine::model::Model;
use crate::engine::rig::SensorRig;
use crate::engine::state::RunState;
use crate::engine::tick::{StageTimers, tick};
use crate::error::Error;
use roboloop_perception::mask::Mask;

/// Writes the robot's mask against the labels' as an RGB PNG: green where both say
/// positive (floor, road, workpiece), black where both say negative, red where the mask
/// says positive and the labels do not (the error that drives into an obstacle), blue where
/// the mask misses a positive pixel.
fn write_mask_comparison(path: &Path, mask: &Mask, truth: &Mask) -> Result<(), Error> {
    let rgb: Vec<u8> = mask
        .data
        .iter()
        .zip(&truth.data)
        .flat_map(|(&m, &t)| match (m != 0, t != 0) {
            (true, true) => [40, 170, 60],
            (false, false) => [0, 0, 0],
            (true, false) => [230, 30, 30],
            (false, true) => [40, 90, 230],
        })
        .collect();
    image::save_buffer_with_format(
        path,
        &rgb,
        mask.width,
        mask.height,
        image::ExtendedColorType::Rgb8,
        image::ImageFormat::Png,
    )
    .map_err(|e| Error::Io {
        path: path.to_owned(),
        source: std::io::Error::other(e),
    })
}

/// Runs `model` until every camera has taken `frames` frames (or the run ends) and writes
/// `out_dir/<robot>/<k>_{colour,labels,depth}.png`, for every robot kind with a camera
/// (the arm's eye-in-hand camera shoots when its scan asks). Returns the files written.
pub fn render_frames(
    model: &Model,
    backend: BackendChoice,
    frames: u64,
    out_dir: &Path,
) -> Result<Vec<PathBuf>, Error> {
    let mut state = RunState::initial(model)?;
    let Some(mut rig) = SensorRig::new(model, &state, backend)? else {
        return Err(Error::Unsupported(format!(
            "scenario '{}' has no camera to render",
            model.scenario.name
        )));
    };
    let mut written = Vec::new();
    let mut timers = StageTimers::default();
    let mut saved = vec![0u64; model.robots.len()];
    loop {
        let ending = tick(model, &mut state, Some(&mut rig), &mut timers);
        let mut all_done = true;
        for ((r, x), saved) in model.robots.iter().zip(&rig.scratch).zip(&mut saved) {
            let Some(out) = x.as_ref().and_then(|x| x.camera_output()) else {
                continue;
            };
            all_done &= *saved >= frames;
            if out.frames == *saved || *saved >= frames {
                continue;
            }
            *saved = out.frames;
            let dir = out_dir.join(r.name());
            std::fs::create_dir_all(&dir).map_err(|source| Error::Io {
                path: dir.clone(),
                source,
            })?;
            let k = format!("{:04}", out.frames - 1);
            let colour = dir.join(format!("{k}_colour.png"));
            let labels = dir.join(format!("{k}_labels.png"));
            let depth = dir.join(format!("{k}_depth.png"));
            png::write_color(&colour, &out.frame)?;
            png::write_labels(&labels, &out.frame)?;
            png::write_depth(&depth, &out.frame)?;
            written.extend([colour, labels, depth]);
            if out.segmenter.is_some() || out.external {
                let mask = dir.join(format!("{k}_mask.png"));
                write_mask_comparison(&mask, &out.floor, &out.truth)?;
                written.push(mask);
            }
        }
        if all_done || ending.is_some() {
            return Ok(written);
        }
    }
}
