//! `roboloop batch`: every (scenario, configuration, seed) of an experiment.

use std::ffi::OsString;
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use roboloop::tools::batch::Workers;
use roboloop::tools::batch::results::{CORRUPT_FILE, RUNS_FILE};
use roboloop_sim::render::BackendChoice;

use super::SeedRange;

/// Run every (scenario, configuration, seed) of an experiment in parallel and write
/// DIR/runs.jsonl (one line per finished run) and DIR/summary.json (success rates with
/// Wilson 95 % intervals, statistics of every metric). Re-running resumes: finished
/// runs are skipped; lines of runs.jsonl that are not records are moved into
/// DIR/runs.corrupt.jsonl. One batch per folder at a time (DIR/batch.lock). Exit status
/// 1 when any run ended in error.
#[derive(clap::Args, Debug)]
pub struct Args {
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
    /// Sweep a field over values, PATH=V1,V2,... (commas inside JSON brackets or quotes do
    /// not split; repeatable: the grid of all
    /// combinations), e.g. robots[0].sensors.camera.tilt_down_deg=20,30.
    #[arg(long = "set")]
    sets: Vec<roboloop::tools::batch::SweepAxis>,
    /// Write one MCAP recording per run into OUT/recordings/.
    #[arg(long)]
    record: bool,
    /// Run only share K of N (K in 0..N) of the runs, e.g. --shard
    /// $SLURM_ARRAY_TASK_ID/8 or --shard $JOB_COMPLETION_INDEX/8; merge the outputs.
    #[arg(long)]
    shard: Option<roboloop::tools::batch::Shard>,
    /// Render backend: auto, gl, vulkan, metal, dx12.
    #[arg(long, default_value = "auto")]
    backend: BackendChoice,
    /// Run again the runs recorded as `error`; the new record supersedes the old one.
    #[arg(long)]
    retry_errors: bool,
    /// Where the runs execute: processes (a worker process per job), threads (a thread
    /// per job, in this process) or auto (processes for more than one job). On llvmpipe
    /// the threads of one process rasterize one frame at a time.
    #[arg(long, default_value = "auto", value_parser = ["auto", "threads", "processes"])]
    workers: String,
    /// Serve runs to a parent batch: read SCENARIO CONFIG SEED lines on standard input,
    /// write each run's record on standard output (what `--workers processes` starts).
    #[arg(long, hide = true)]
    serve_worker: bool,
}

/// Runs the batch.
pub fn execute(args: Args) -> anyhow::Result<ExitCode> {
    let Args {
        scenes,
        seeds,
        jobs,
        out,
        sets,
        record,
        shard,
        backend,
        retry_errors,
        workers,
        serve_worker,
    } = args;
    let plan = roboloop::tools::batch::BatchPlan::new(&scenes, seeds.0.clone(), &sets)?;
    let jobs = jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let options = roboloop::tools::batch::BatchOptions {
        jobs,
        shard,
        backend,
        record,
        retry_errors,
    };
    if serve_worker {
        let stdin = std::io::stdin().lock();
        roboloop::tools::batch::serve_worker(
            &plan,
            options,
            &out,
            stdin,
            std::io::stdout().lock(),
        )?;
        return Ok(ExitCode::SUCCESS);
    }
    let workers = if workers == "threads" || (workers == "auto" && jobs <= 1) {
        Workers::Threads
    } else {
        // The worker rebuilds the same plan from the same arguments.
        let mut command: Vec<OsString> = vec![
            std::env::current_exe()?.into(),
            "batch".into(),
            "--serve-worker".into(),
        ];
        command.extend(scenes.iter().map(|p| p.clone().into_os_string()));
        command.push("--seeds".into());
        command.push(format!("{}..{}", seeds.0.start, seeds.0.end).into());
        for axis in &sets {
            command.push("--set".into());
            command.push(format!("{}={}", axis.path, axis.values.join(",")).into());
        }
        command.push("--backend".into());
        command.push(backend.to_string().into());
        command.push("--out".into());
        command.push(out.clone().into_os_string());
        if record {
            command.push("--record".into());
        }
        Workers::Processes { command }
    };
    let result = roboloop::tools::batch::run_batch_with(&plan, options, &out, &workers)?;
    let mut stdout = std::io::stdout().lock();
    let _ = write!(stdout, "{}", result.summary.table());
    let _ = writeln!(
        stdout,
        "{} run(s) done ({} retried), {} already in {}, {} error(s)",
        result.ran,
        result.retried,
        result.skipped,
        out.join(RUNS_FILE).display(),
        result.errors
    );
    if result.not_retried > 0 {
        let _ = writeln!(
            stdout,
            "{} error run(s) not retried (--retry-errors runs them again)",
            result.not_retried
        );
    }
    if !result.set_aside.is_empty() {
        let _ = writeln!(
            stdout,
            "{} line(s) of {} were not records, moved to {}",
            result.set_aside.len(),
            RUNS_FILE,
            out.join(CORRUPT_FILE).display()
        );
    }
    Ok(if result.errors > 0 {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}
