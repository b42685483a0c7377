//! `roboloop render`: run a scenario and write each camera's first frames as PNGs
//! (colour, labels as a colour map, depth as a grey ramp).

use std::path::{Path, PathBuf};

use roboloop_sim::render::{BackendChoice, png};

use crate::error::Error;
use crate::model::Model;
use crate::rig::SensorRig;
use crate::state::RunState;
use crate::tick::{StageTimers, tick};

/// Runs `model` until every camera has taken `frames` frames (or the run ends) and writes
/// `out_dir/<robot>/<k>_{colour,labels,depth}.png`. Returns the files written.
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
    loop {
        let n = state.step;
        let ending = tick(model, &mut state, Some(&mut rig), &mut timers);
        let mut all_done = true;
        let wheeled = model.robots.iter().enumerate().filter_map(|(i, r)| {
            let out = rig.outputs.get(i)?.as_ref()?;
            let camera = r.camera.as_ref()?;
            Some((&r.name, camera, out, state.robots[i].metrics.camera_frames))
        });
        let flying = model
            .quadrotors
            .iter()
            .zip(&rig.quads)
            .zip(&state.quadrotors)
            .map(|((q, s), st)| (&q.name, &q.camera, &s.out, st.metrics.camera_frames));
        for (name, camera, out, taken) in wheeled.chain(flying) {
            all_done &= taken >= frames;
            if !n.is_multiple_of(camera.period) || taken > frames {
                continue;
            }
            let dir = out_dir.join(name);
            std::fs::create_dir_all(&dir).map_err(|source| Error::Io {
                path: dir.clone(),
                source,
            })?;
            let k = format!("{:04}", taken - 1);
            let colour = dir.join(format!("{k}_colour.png"));
            let labels = dir.join(format!("{k}_labels.png"));
            let depth = dir.join(format!("{k}_depth.png"));
            png::write_color(&colour, &out.frame)?;
            png::write_labels(&labels, &out.frame)?;
            png::write_depth(&depth, &out.frame)?;
            written.extend([colour, labels, depth]);
        }
        if all_done || ending.is_some() {
            return Ok(written);
        }
    }
}
