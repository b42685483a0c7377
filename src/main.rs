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
    /// Run every (scenario, configuration, seed) of an experiment in parallel and write
    /// DIR/runs.jsonl (one line per finished run) and DIR/summary.json (success rates with
    /// Wilson 95 % intervals, statistics of every metric). Re-running resumes: finished
    /// runs are skipped. Exit status 1 when any run ended in error.
    Batch {
        /// Scenario files (RON).
        #[arg(required = true)]
        scenes: Vec<PathBuf>,
        /// Seeds as a half-open range A..B.
        #[arg(long, default_value = "0..10")]
        seeds: SeedRange,
        /// Parallel runs [default: the number of cores].
        #[arg(long)]
        jobs: Option<usize>,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
        /// Sweep a field over values, PATH=V1,V2,... (repeatable: the grid of all
        /// combinations), e.g. robots[0].sensors.camera.tilt_down_deg=20,30.
        #[arg(long = "set")]
        sets: Vec<roboloop::batch::SweepAxis>,
        /// Run only share K of N (K in 0..N) of the runs, e.g. --shard
        /// $SLURM_ARRAY_TASK_ID/8 or --shard $JOB_COMPLETION_INDEX/8; merge the outputs.
        #[arg(long)]
        shard: Option<roboloop::batch::Shard>,
        /// Render backend: auto, gl, vulkan, metal, dx12.
        #[arg(long, default_value = "auto")]
        backend: BackendChoice,
    },
    /// Merge the runs.jsonl of several batch folders (shards) into OUT/runs.jsonl and
    /// OUT/summary.json: the same summary an unsharded batch writes.
    Merge {
        /// Batch output folders.
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
    },
    /// Measure this machine: renderer frames/s at 128x96..640x480 with readback, and the
    /// closed-loop real-time factor and per-stage split of each shipped scenario. Build
    /// with --release for meaningful numbers.
    Bench {
        /// Print JSON instead of the table.
        #[arg(long)]
        json: bool,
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

/// A half-open seed range `A..B`.
#[derive(Clone, Debug)]
struct SeedRange(std::ops::Range<u64>);

impl std::str::FromStr for SeedRange {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let (a, b) = s
            .split_once("..")
            .ok_or_else(|| format!("'{s}' is not A..B"))?;
        let a: u64 = a
            .trim()
            .parse()
            .map_err(|_| format!("'{a}' is not a seed"))?;
        let b: u64 = b
            .trim()
            .parse()
            .map_err(|_| format!("'{b}' is not a seed"))?;
        if b <= a {
            return Err(format!("'{s}' is empty"));
        }
        Ok(Self(a..b))
    }
}

fn execute(command: Command) -> anyhow::Result<ExitCode> {
    match command {
        Command::Batch {
            scenes,
            seeds,
            jobs,
            out,
            sets,
            shard,
            backend,
        } => {
            let plan = roboloop::batch::BatchPlan::new(&scenes, seeds.0, &sets)?;
            let jobs =
                jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
            let options = roboloop::batch::BatchOptions {
                jobs,
                shard,
                backend,
            };
            let result = roboloop::batch::run_batch(&plan, options, &out)?;
            let mut stdout = std::io::stdout().lock();
            let _ = write!(stdout, "{}", result.summary.table());
            let _ = writeln!(
                stdout,
                "{} run(s) done, {} already in {}, {} error(s)",
                result.ran,
                result.skipped,
                out.join("runs.jsonl").display(),
                result.errors
            );
            Ok(if result.errors > 0 {
                ExitCode::from(1)
            } else {
                ExitCode::SUCCESS
            })
        }
        Command::Bench { json, backend } => {
            let scenes = [
                std::path::Path::new("scenes/mr_go_to_goal.ron"),
                std::path::Path::new("scenes/mr_scenario2.ron"),
            ];
            let report = roboloop::bench::run_bench(&scenes, backend)?;
            let text = if json {
                serde_json::to_string_pretty(&report)? + "\n"
            } else {
                report.table()
            };
            let _ = write!(std::io::stdout(), "{text}");
            Ok(ExitCode::SUCCESS)
        }
        Command::Merge { dirs, out } => {
            let mut records = Vec::new();
            for dir in &dirs {
                records.extend(roboloop::batch::results::read_records(dir)?);
            }
            records.sort_by(|a, b| a.key.cmp(&b.key));
            records.dedup_by(|a, b| a.key == b.key);
            std::fs::create_dir_all(&out)?;
            let mut lines = String::new();
            for r in &records {
                lines.push_str(&serde_json::to_string(r)?);
                lines.push('\n');
            }
            roboloop::report::write_atomic(&out.join("runs.jsonl"), lines.as_bytes())?;
            let summary = roboloop::batch::Summary::of(&records);
            roboloop::batch::runner::write_summary(&summary, &out)?;
            let _ = write!(std::io::stdout(), "{}", summary.table());
            Ok(ExitCode::SUCCESS)
        }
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
