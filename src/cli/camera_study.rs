//! `roboloop camera-study`: the bird's-eye mask's sensitivity to camera rotation.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use roboloop_sim::render::BackendChoice;

use super::Overrides;

/// The camera-rotation study of irdc-net-mobile-robot.txt Table 4: the robot's camera
/// turned about its own x axis (pitch, + up) and y axis (pan, + right) while the
/// bird's-eye projection keeps the nominal homography; prints the bird's-eye mask's
/// accuracy against the nominal camera's ground-truth bird's-eye mask per angle, over
/// frames at poses drawn from the seed.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The scenario file (RON); its first wheeled robot with a camera is studied.
    scene: PathBuf,
    /// Frames (robot poses) to render.
    #[arg(long, default_value_t = 40)]
    frames: usize,
    /// Override the scenario's seed (it draws the poses and the randomisation).
    #[arg(long)]
    seed: Option<u64>,
    /// Angles per axis, radians, comma-separated [default: Table 4's, 0 to 0.15].
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    angles: Option<Vec<f64>>,
    /// Print JSON instead of the table.
    #[arg(long)]
    json: bool,
    /// Render backend: auto, gl, vulkan, metal, dx12.
    #[arg(long, default_value = "auto")]
    backend: BackendChoice,
    #[command(flatten)]
    overrides: Overrides,
}

/// Runs the study.
pub fn execute(args: Args) -> anyhow::Result<ExitCode> {
    let Args {
        scene,
        frames,
        seed,
        angles,
        json,
        backend,
        overrides,
    } = args;
    let model = roboloop::run::prepare_with(&scene, seed, &overrides.sets)?;
    let options = roboloop::tools::camera_study::StudyOptions {
        frames,
        angles_rad: angles
            .unwrap_or_else(|| roboloop::tools::camera_study::DEFAULT_ANGLES_RAD.to_vec()),
        backend,
    };
    let report = roboloop::tools::camera_study::run_study(&model, &options)
        .with_context(|| format!("camera study of {}", scene.display()))?;
    super::print_json_or_table(json, &report, || report.table())
}
