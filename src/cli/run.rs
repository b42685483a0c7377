//! `roboloop run`: one scenario, headless, to `report.json` and `trace.csv`.

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use roboloop_sim::render::BackendChoice;

use super::SceneArgs;

/// Run a scenario headlessly and write report.json and trace.csv.
///
/// Exit status: 0 when the run completed (whether the task succeeded or failed; a failed
/// task is a result), 1 when the run ended in error (divergence), 2 when the scenario
/// could not be loaded.
#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(flatten)]
    scene: SceneArgs,
    /// Output folder [default: out/<scenario name>-seed<seed>].
    #[arg(long)]
    out: Option<PathBuf>,
    /// Render backend: auto (WGPU_BACKEND or the best available), gl, vulkan, metal,
    /// dx12.
    #[arg(long, default_value = "auto")]
    backend: BackendChoice,
    /// Also write OUT/run.mcap (Foxglove schemas: transforms, camera images and masks,
    /// planned paths, commands, metrics).
    #[arg(long)]
    record: bool,
    /// The recording's format: foxglove (JSON schemas) or ros2 (ros2msg schemas and CDR:
    /// TFMessage, Image, CameraInfo, Odometry, Path, OccupancyGrid, Twist, JointState,
    /// WrenchStamped, for ros2 bag and rviz). Implies --record.
    #[arg(long, value_name = "FORMAT")]
    record_format: Option<roboloop::outputs::record::RecordFormat>,
}

/// Runs it.
pub fn execute(args: Args) -> anyhow::Result<ExitCode> {
    let model = args.scene.prepare()?;
    let out = args.out.unwrap_or_else(|| {
        PathBuf::from("out").join(format!(
            "{}-seed{}",
            model.scenario.name, model.scenario.seed
        ))
    });
    let record = match (args.record, args.record_format) {
        (_, Some(format)) => Some(format),
        (true, None) => Some(roboloop::outputs::record::RecordFormat::Foxglove),
        (false, None) => None,
    };
    let report = roboloop::run_to_dir(&model, args.backend, &out, record)
        .with_context(|| format!("running {}", args.scene.scene.display()))?;
    // Printing may fail (a closed pipe); the run's files are already written.
    let mut stdout = std::io::stdout().lock();
    let _ = writeln!(
        stdout,
        "{}: {} ({}) in {:.2} s simulated, {:.2} s wall ({:.1}x real time); wrote {}",
        report.scenario,
        serde_json::to_string(&report.outcome)?.trim_matches('"'),
        report.reason,
        report.sim_time_secs,
        report.wall_time_secs,
        report.real_time_factor,
        out.display()
    );
    for (k, v) in &report.metrics {
        let _ = writeln!(stdout, "  {k} = {v}");
    }
    Ok(match report.outcome {
        roboloop::Outcome::Error => ExitCode::from(1),
        _ => ExitCode::SUCCESS,
    })
}
