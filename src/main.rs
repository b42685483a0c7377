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
        /// Also write OUT/run.mcap (Foxglove schemas: transforms, camera images and masks,
        /// planned paths, commands, metrics).
        #[arg(long)]
        record: bool,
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
        /// Write one MCAP recording per run into OUT/recordings/.
        #[arg(long)]
        record: bool,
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
    /// Render a segmentation dataset: each scenario run closed loop over consecutive
    /// seeds with extra domain randomisation, every k-th camera frame written as
    /// DIR/images/N.png and DIR/labels/N.png (255 = the robot's positive classes), listed
    /// with its split (9:1 by run) in DIR/manifest.json.
    Dataset {
        /// Scenario files (RON), used in turn.
        #[arg(required = true)]
        scenes: Vec<PathBuf>,
        /// Pairs to write.
        #[arg(long, default_value_t = 1000)]
        frames: usize,
        /// Keep every this many camera frames of a run.
        #[arg(long, default_value_t = 12)]
        every: u64,
        /// Pairs per run at most.
        #[arg(long, default_value_t = 20)]
        frames_per_run: usize,
        /// No pair before this simulated time, seconds (e.g. skip a take-off).
        #[arg(long, default_value_t = 0.0)]
        start_secs: f64,
        /// First seed (runs use seed, seed+1, ...).
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Floor textures to draw from, comma-separated (e.g. FloorTiles,Plain,Wood).
        #[arg(long, value_delimiter = ',')]
        floor_textures: Option<Vec<String>>,
        /// Probability of compositing a frame's foreground onto a random procedural
        /// background (peg-in-hole-segmentation.txt, Algorithm 1), 0-1.
        #[arg(long, default_value_t = 0.0)]
        composite: f64,
        /// Probability, per obstacle and wall and run, of a wide draw of its look: any
        /// albedo (half of the time one close to the floor's), and a texture from the
        /// floor set or the walls' (so colour alone cannot tell obstacle from floor), 0-1.
        #[arg(long, default_value_t = 0.0)]
        wide_colours: f64,
        /// Only the scenarios' own randomisation.
        #[arg(long)]
        no_randomize: bool,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
        /// Render backend: auto, gl, vulkan, metal, dx12.
        #[arg(long, default_value = "auto")]
        backend: BackendChoice,
    },
    /// Train a segmentation model on a dataset (Adam 1e-3, balanced cross-entropy), with a
    /// checkpoint after each epoch next to the output (FILE.ckpt.safetensors).
    Train {
        /// Dataset folder (from `roboloop dataset`).
        #[arg(long)]
        data: PathBuf,
        /// binary_segnet, real_segnet or irdc.
        #[arg(long, default_value = "binary_segnet")]
        arch: String,
        /// Base width in channels.
        #[arg(long, default_value_t = 16)]
        width: usize,
        /// Epochs in total.
        #[arg(long, default_value_t = 10)]
        epochs: usize,
        /// Seed of weights, order and augmentation.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Threads [default: one per core].
        #[arg(long, default_value_t = 0)]
        threads: usize,
        /// Images per step.
        #[arg(long, default_value_t = 8)]
        batch: usize,
        /// Steps per epoch at most.
        #[arg(long)]
        max_steps: Option<usize>,
        /// Extra weight on the negative class's cross-entropy, on top of the balanced
        /// weights: above 1, a negative pixel taken for positive (for the floor task, an
        /// obstacle taken for floor) costs that many times more. 1 is the seeds' loss.
        #[arg(long, default_value_t = 1.0)]
        negative_weight: f32,
        /// Learning-rate schedule: constant (Adam at --lr throughout, as in the seeds) or
        /// cosine (annealed from --lr to 0 over the run).
        #[arg(long, default_value = "constant")]
        lr_schedule: String,
        /// Adam's learning rate (the seeds' 1e-3); for fine-tuning with --init, smaller.
        #[arg(long, default_value_t = 1e-3)]
        lr: f32,
        /// Fine-tune: start from this trained model's weights (same --arch and --width)
        /// instead of seeded random ones, with a fresh optimiser.
        #[arg(long)]
        init: Option<PathBuf>,
        /// Continue from the checkpoint next to --out if it exists.
        #[arg(long)]
        resume: bool,
        /// The model file to write (.safetensors).
        #[arg(long)]
        out: PathBuf,
    },
    /// Score segmentation models on a dataset: accuracy, IoU, Dice, mIoU, latency (median
    /// ms per frame on one thread), frames/s, parameters and size.
    Eval {
        /// Model files (.safetensors).
        #[arg(long = "model", required = true)]
        models: Vec<PathBuf>,
        /// Dataset folder.
        #[arg(long)]
        data: PathBuf,
        /// Print JSON instead of the table.
        #[arg(long)]
        json: bool,
    },
    /// Draw the figures of a run folder (from `run --out DIR`: trajectory over the map,
    /// steering-angle change, a quadrotor's track over the road, an arm's peg and force)
    /// or of a batch folder (from `batch --out DIR`: success rates with Wilson 95 %
    /// intervals), as PNG and SVG.
    Plot {
        /// The run or batch output folder.
        dir: PathBuf,
        /// Folder for the figures [default: DIR/figures].
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// The camera-rotation study of irdc-net-mobile-robot.txt Table 4: the robot's camera
    /// turned about its own x axis (pitch, + up) and y axis (pan, + right) while the
    /// bird's-eye projection keeps the nominal homography; prints the bird's-eye mask's
    /// accuracy against the nominal camera's ground-truth bird's-eye mask per angle, over
    /// frames at poses drawn from the seed.
    CameraStudy {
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
    },
    /// Validate scenario files without running them; prints one line per problem.
    Check {
        /// Scenario files (RON).
        #[arg(required = true)]
        files: Vec<PathBuf>,
    },
}

/// Mesa's llvmpipe rasterizes on worker threads by default (one per core). At this
/// simulator's camera sizes (160x120 at 30 Hz) the hand-off to them and back costs more than
/// they save, and a batch job is meant to use one core: `mr_scenario2` with the floor model
/// ran at 15.1x real time with the workers and 16.6x without, `uav_road` at 15.4x and 20.6x
/// (this 2-core machine, same traces bit for bit). So, unless the user set it, llvmpipe
/// draws on the calling thread. GPU drivers ignore the variable.
#[allow(unsafe_code)]
fn rasterize_on_the_calling_thread() {
    if std::env::var_os("LP_NUM_THREADS").is_none() {
        // SAFETY: called first thing in `main`, before any thread exists that could read
        // or write the environment concurrently.
        unsafe { std::env::set_var("LP_NUM_THREADS", "0") };
    }
}

fn main() -> ExitCode {
    rasterize_on_the_calling_thread();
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
            eprintln!("error: {}", error_chain(&e));
            ExitCode::from(2)
        }
    }
}

/// An error and its causes, `a: b: c`, leaving out a cause its parent's text already ends
/// with (our errors spell out their cause, `FILE: why`; `{:#}` would repeat it).
fn error_chain(e: &anyhow::Error) -> String {
    let mut text = e.to_string();
    for cause in e.chain().skip(1) {
        let cause = cause.to_string();
        if !text.ends_with(&cause) {
            text.push_str(": ");
            text.push_str(&cause);
        }
    }
    text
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
            record,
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
                record,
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
                std::path::Path::new("scenes/mr_corridor.ron"),
                std::path::Path::new("scenes/uav_road.ron"),
                std::path::Path::new("scenes/arm_peg_in_hole.ron"),
                std::path::Path::new("scenes/factory.ron"),
            ];
            let mut models: Vec<(PathBuf, [u32; 2])> = Vec::new();
            for (file, size) in [
                ("floor_binary_segnet", [160, 120]),
                ("floor_real_segnet", [160, 120]),
                ("floor_irdc", [160, 120]),
                ("road_binary_segnet", [128, 96]),
            ] {
                let p = PathBuf::from(format!("assets/models/{file}.safetensors"));
                if p.exists() {
                    models.push((p, size));
                }
            }
            let models: Vec<(&std::path::Path, [u32; 2])> =
                models.iter().map(|(p, s)| (p.as_path(), *s)).collect();
            let report = roboloop::bench::run_bench(&scenes, &models, backend)?;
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
            record,
        } => {
            let model = roboloop::prepare(&scene, seed)?;
            let out = out.unwrap_or_else(|| {
                PathBuf::from("out").join(format!(
                    "{}-seed{}",
                    model.scenario.name, model.scenario.seed
                ))
            });
            let report = roboloop::run_to_dir(&model, backend, &out, record)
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
        Command::Dataset {
            scenes,
            frames,
            every,
            frames_per_run,
            start_secs,
            seed,
            floor_textures,
            composite,
            wide_colours,
            no_randomize,
            out,
            backend,
        } => {
            if !(0.0..=1.0).contains(&composite) {
                anyhow::bail!("--composite must be a probability in [0, 1], not {composite}");
            }
            if !(0.0..=1.0).contains(&wide_colours) {
                anyhow::bail!("--wide-colours must be a probability in [0, 1], not {wide_colours}");
            }
            if no_randomize && wide_colours > 0.0 {
                anyhow::bail!(
                    "--wide-colours is a randomisation: it cannot go with --no-randomize"
                );
            }
            let mut options = roboloop::dataset::DatasetOptions {
                frames,
                every,
                frames_per_run,
                start_secs,
                seed,
                randomize: !no_randomize,
                backend,
                composite,
                wide_colours,
                ..Default::default()
            };
            if let Some(names) = floor_textures {
                options.floor_textures = names
                    .iter()
                    .map(|n| {
                        ron::from_str::<roboloop_sim::TextureKind>(n)
                            .with_context(|| format!("--floor-textures: unknown texture '{n}'"))
                    })
                    .collect::<anyhow::Result<_>>()?;
            }
            let bar = indicatif::ProgressBar::new(frames as u64);
            let manifest = roboloop::dataset::generate(&scenes, &options, &out, |n| {
                bar.set_position(n as u64);
            })?;
            bar.finish_and_clear();
            let val = manifest.frames.iter().filter(|f| f.split == "val").count();
            let _ = writeln!(
                std::io::stdout(),
                "wrote {} pairs ({} train, {val} val) of {}x{} to {}",
                manifest.frames.len(),
                manifest.frames.len() - val,
                manifest.width,
                manifest.height,
                out.display()
            );
            Ok(ExitCode::SUCCESS)
        }
        Command::Train {
            data,
            arch,
            width,
            epochs,
            seed,
            threads,
            batch,
            max_steps,
            negative_weight,
            lr_schedule,
            lr,
            init,
            resume,
            out,
        } => {
            let schedule = roboloop_perception::segnet::LrSchedule::from_name(&lr_schedule)
                .with_context(|| {
                    format!("--lr-schedule: unknown schedule '{lr_schedule}' (constant, cosine)")
                })?;
            let arch = roboloop_perception::segnet::Arch::from_name(&arch).with_context(|| {
                format!("--arch: unknown architecture '{arch}' (binary_segnet, real_segnet, irdc)")
            })?;
            let options = roboloop::learn::TrainOptions {
                data,
                arch,
                width,
                epochs,
                seed,
                threads,
                batch_size: batch,
                max_steps_per_epoch: max_steps,
                negative_weight,
                schedule,
                out: out.clone(),
                resume,
                init,
                learning_rate: lr,
            };
            let trained = roboloop::learn::run_train(&options)?;
            let last = trained.history.last();
            let _ = writeln!(
                std::io::stdout(),
                "wrote {} ({} epochs; val IoU {})",
                out.display(),
                trained.history.len(),
                last.and_then(|s| s.val.iou_positive())
                    .map_or("-".into(), |v| format!("{v:.4}"))
            );
            Ok(ExitCode::SUCCESS)
        }
        Command::Eval { models, data, json } => {
            let rows = roboloop::learn::run_eval(&models, &data)?;
            let text = if json {
                serde_json::to_string_pretty(&rows)? + "\n"
            } else {
                roboloop::learn::eval_table(&rows)
            };
            let _ = write!(std::io::stdout(), "{text}");
            Ok(ExitCode::SUCCESS)
        }
        Command::Plot { dir, out } => {
            let out = out.unwrap_or_else(|| dir.join("figures"));
            // The error's text already ends with its cause (`FILE: why`); `{:#}` would
            // print the cause a second time.
            let plotted =
                roboloop::plot::plot(&dir, &out).map_err(|e| anyhow::anyhow!(e.to_string()))?;
            for note in &plotted.notes {
                eprintln!("note: {note}");
            }
            let mut stdout = std::io::stdout().lock();
            for file in &plotted.files {
                let _ = writeln!(stdout, "wrote {}", file.display());
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::CameraStudy {
            scene,
            frames,
            seed,
            angles,
            json,
            backend,
        } => {
            let model = roboloop::prepare(&scene, seed)?;
            let options = roboloop::camera_study::StudyOptions {
                frames,
                angles_rad: angles
                    .unwrap_or_else(|| roboloop::camera_study::DEFAULT_ANGLES_RAD.to_vec()),
                backend,
            };
            let report = roboloop::camera_study::run_study(&model, &options)
                .with_context(|| format!("camera study of {}", scene.display()))?;
            let text = if json {
                serde_json::to_string_pretty(&report)? + "\n"
            } else {
                report.table()
            };
            let _ = write!(std::io::stdout(), "{text}");
            Ok(ExitCode::SUCCESS)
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
