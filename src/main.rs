//! The `roboloop` command line.

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use clap::{Parser, Subcommand};
use roboloop_sim::render::BackendChoice;

/// roboloop: a closed-loop robotics simulator (rapier3d physics, wgpu rendering,
/// segmentation, planners and controllers), driven by RON scenario files.
#[derive(Parser, Debug)]
#[command(version, about, long_about = None, propagate_version = true)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Run a scenario headlessly and write report.json and trace.csv.
    ///
    /// Exit status: 0 when the run completed (whether the task succeeded or failed; a
    /// failed task is a result), 1 when the run ended in error (divergence), 2 when the
    /// scenario could not be loaded.
    Run {
        /// The scenario file (RON).
        scene: PathBuf,
        /// Override the scenario's seed.
        #[arg(long)]
        seed: Option<u64>,
        /// Output folder [default: out/<scenario name>-seed<seed>].
        #[arg(long)]
        out: Option<PathBuf>,
        /// Render backend: auto (WGPU_BACKEND or the best available), gl, vulkan, metal,
        /// dx12.
        #[arg(long, default_value = "auto")]
        backend: BackendChoice,
    },
    /// Run a scenario and write each camera's first frames as PNGs: colour, labels as a
    /// colour map, depth as a grey ramp (out/<robot>/<k>_{colour,labels,depth}.png).
    Render {
        /// The scenario file (RON).
        scene: PathBuf,
        /// Frames per camera.
        #[arg(long, default_value_t = 1)]
        frames: u64,
        /// Override the scenario's seed.
        #[arg(long)]
        seed: Option<u64>,
        /// Output folder [default: out/<scenario name>-render].
        #[arg(long)]
        out: Option<PathBuf>,
        /// Render backend: auto, gl, vulkan, metal, dx12.
        #[arg(long, default_value = "auto")]
        backend: BackendChoice,
    },
    /// Validate scenario files without running them; prints one line per problem.
    Check {
        /// Scenario files (RON).
        #[arg(required = true)]
        files: Vec<PathBuf>,
    },
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| {
                tracing_subscriber::EnvFilter::new("warn,wgpu_hal::gles::egl=off")
            }),
        )
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    match execute(cli.command) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}

fn execute(command: Command) -> anyhow::Result<ExitCode> {
    match command {
        Command::Render {
            scene,
            frames,
            seed,
            out,
            backend,
        } => {
            let model = roboloop::prepare(&scene, seed)?;
            let out = out.unwrap_or_else(|| {
                PathBuf::from("out").join(format!("{}-render", model.scenario.name))
            });
            let files = roboloop::render_frames::render_frames(&model, backend, frames, &out)?;
            let _ = writeln!(
                std::io::stdout(),
                "wrote {} PNG files to {}",
                files.len(),
                out.display()
            );
            Ok(ExitCode::SUCCESS)
        }
        Command::Run {
            scene,
            seed,
            out,
            backend,
        } => {
            let model = roboloop::prepare(&scene, seed)?;
            let out = out.unwrap_or_else(|| {
                PathBuf::from("out").join(format!(
                    "{}-seed{}",
                    model.scenario.name, model.scenario.seed
                ))
            });
            let report = roboloop::run_to_dir(&model, backend, &out)
                .with_context(|| format!("running {}", scene.display()))?;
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
        Command::Check { files } => {
            let mut bad = 0;
            for file in &files {
                match roboloop::scenario::load(file) {
                    Ok(s) => println!(
                        "{}: ok ({}, {} robot(s))",
                        file.display(),
                        s.name,
                        s.robots.len()
                    ),
                    Err(e) => {
                        bad += 1;
                        eprintln!("{e}");
                    }
                }
            }
            Ok(if bad == 0 {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(2)
            })
        }
    }
}
