//! `roboloop render`: each camera's first frames as PNGs.

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use roboloop_sim::render::BackendChoice;

use super::SceneArgs;

/// Run a scenario and write each camera's first frames as PNGs: colour, labels as a colour
/// map, depth as a grey ramp (out/<robot>/<k>_{colour,labels,depth}.png), for every robot
/// with a camera (the arm's when its scan shoots); with a model in the loop also its mask
/// against the labels' (<k>_mask.png: green both floor, red the model's false floor, blue
/// its missed floor).
#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(flatten)]
    scene: SceneArgs,
    /// Frames per camera.
    #[arg(long, default_value_t = 1)]
    frames: u64,
    /// Output folder [default: out/<scenario name>-render].
    #[arg(long)]
    out: Option<PathBuf>,
    /// Render backend: auto, gl, vulkan, metal, dx12.
    #[arg(long, default_value = "auto")]
    backend: BackendChoice,
}

/// Renders them.
pub fn execute(args: Args) -> anyhow::Result<ExitCode> {
    let model = args.scene.prepare()?;
    let out = args
        .out
        .unwrap_or_else(|| PathBuf::from("out").join(format!("{}-render", model.scenario.name)));
    let files =
        roboloop::tools::render_frames::render_frames(&model, args.backend, args.frames, &out)?;
    let _ = writeln!(
        std::io::stdout(),
        "wrote {} PNG files to {}",
        files.len(),
        out.display()
    );
    Ok(ExitCode::SUCCESS)
}
