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
    /// Serve the run live over Foxglove's WebSocket protocol (the --record channels) at
    /// ws://HOST:PORT, paced by --pace; open it in Foxglove with "Open connection".
    #[arg(long)]
    live: bool,
    /// The live view's port (0: any free one, printed).
    #[arg(long, default_value_t = 8765)]
    port: u16,
    /// The live view's address; 127.0.0.1 keeps it on this machine.
    #[arg(long, default_value = "127.0.0.1")]
    host: std::net::IpAddr,
    /// With --live: simulated seconds per wall second (1.0: real time), or "max".
    #[arg(long, default_value = "1.0", value_parser = parse_pace)]
    pace: Pace,
}

/// `--pace`: a factor of real time, or as fast as possible.
#[derive(Clone, Copy, Debug)]
pub struct Pace(Option<f64>);

fn parse_pace(s: &str) -> Result<Pace, String> {
    if s == "max" {
        return Ok(Pace(None));
    }
    match s.parse::<f64>() {
        Ok(f) if f.is_finite() && f > 0.0 => Ok(Pace(Some(f))),
        _ => Err(format!(
            "--pace takes a positive factor of real time or \"max\", not '{s}'"
        )),
    }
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
    let mut live = Vec::new();
    if args.live {
        let addr = std::net::SocketAddr::new(args.host, args.port);
        let server = roboloop::outputs::live::LiveServer::bind(addr, args.pace.0)
            .with_context(|| format!("serving the live view at ws://{addr}"))?;
        eprintln!(
            "live view at ws://{} (Foxglove: Open connection -> Foxglove WebSocket)",
            server.local_addr()
        );
        live.push(roboloop::outputs::record::Recorder::live(server, &model)?);
    }
    let report = roboloop::run_to_dir_with(&model, args.backend, &out, record, live)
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
