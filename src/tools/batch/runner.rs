//! Running a batch: the runs not yet in `runs.jsonl` (and with `--retry-errors` those
//! recorded as `error`), in parallel on a rayon pool of `jobs` threads or in `jobs`
//! worker processes ([`Workers`]), each isolated (a panic, an error or a dead worker is
//! recorded as an `error` run and the batch goes on), each appended
//! to `runs.jsonl` as it finishes, with the folder locked against a second batch.

use std::collections::BTreeMap;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::Path;
use std::sync::mpsc;
use std::time::Instant;

use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use roboloop_sim::render::BackendChoice;

use crate::engine::state::RunState;
use crate::engine::tick::Outcome;
use crate::error::Error;
use crate::outputs::record::Recorder;
use crate::outputs::report::write_atomic;
use crate::run::simulate_recorded;
use crate::tools::batch::plan::{BatchPlan, RunKey, Shard};
use crate::tools::batch::results::{BadLine, ResultsFile, RunRecord, latest_per_key};
use crate::tools::batch::summary::Summary;

/// How to run a batch.
#[derive(Clone, Copy, Debug)]
pub struct BatchOptions {
    /// Parallel runs.
    pub jobs: usize,
    /// Only this share of the runs.
    pub shard: Option<Shard>,
    /// Render backend of every run.
    pub backend: BackendChoice,
    /// Write one MCAP recording per run into `DIR/recordings/`.
    pub record: bool,
    /// Run again the runs whose last record is an `error`; the new record supersedes it.
    pub retry_errors: bool,
}

/// What a batch did.
#[derive(Clone, Debug)]
pub struct BatchOutcome {
    /// The summary over every run in `runs.jsonl` (earlier ones included).
    pub summary: Summary,
    /// Runs done now (retried ones included).
    pub ran: usize,
    /// Runs done now that were retried `error` runs.
    pub retried: usize,
    /// Runs skipped because `runs.jsonl` already had them (`error` runs not retried
    /// included).
    pub skipped: usize,
    /// Runs of this batch whose last record is an `error` and that were not run again
    /// (no `--retry-errors`).
    pub not_retried: usize,
    /// Runs in `runs.jsonl` whose last record's outcome is `error`.
    pub errors: usize,
    /// Lines of `runs.jsonl` that were not records, moved into `runs.corrupt.jsonl`.
    pub set_aside: Vec<BadLine>,
}

/// The runs of the plan still to do: those without a record, and with `retry_errors`
/// those whose last record is an `error`. Also counts the `error` runs retried and not.
fn to_do(
    plan: &BatchPlan,
    options: BatchOptions,
    records: &[RunRecord],
) -> (Vec<(usize, usize, RunKey)>, usize, usize) {
    let latest: BTreeMap<&RunKey, Outcome> = latest_per_key(records)
        .into_iter()
        .map(|r| (&r.key, r.outcome))
        .collect();
    let (mut retried, mut not_retried) = (0, 0);
    let todo = plan
        .keys(options.shard)
        .into_iter()
        .filter(|(_, _, k)| match latest.get(k) {
            None => true,
            Some(Outcome::Error) if options.retry_errors => {
                retried += 1;
                true
            }
            Some(Outcome::Error) => {
                not_retried += 1;
                false
            }
            Some(_) => false,
        })
        .collect();
    (todo, retried, not_retried)
}

/// Runs the batch into `out_dir` (`runs.jsonl`, `summary.json`), resuming what is there.
/// Holds the folder's lock throughout: a second batch on `out_dir` is refused.
pub fn run_batch(
    plan: &BatchPlan,
    options: BatchOptions,
    out_dir: &Path,
) -> Result<BatchOutcome, Error> {
    run_batch_with(plan, options, out_dir, &Workers::Threads)
}

/// [`run_batch`] with the runs executed by `workers`.
pub fn run_batch_with(
    plan: &BatchPlan,
    options: BatchOptions,
    out_dir: &Path,
    workers: &Workers,
) -> Result<BatchOutcome, Error> {
    let mut results = ResultsFile::open(out_dir)?;
    let total = plan.keys(options.shard).len();
    let (todo, retried, not_retried) = to_do(plan, options, &results.records);
    let ran = todo.len();
    run_all(plan, options, out_dir, &todo, &mut results, workers)?;
    let summary = Summary::of(&results.records);
    write_summary(&summary, out_dir)?;
    let errors = latest_per_key(&results.records)
        .iter()
        .filter(|r| r.outcome == Outcome::Error)
        .count();
    Ok(BatchOutcome {
        summary,
        ran,
        retried,
        skipped: total - ran,
        not_retried,
        errors,
        set_aside: std::mem::take(&mut results.set_aside),
    })
}

/// Where a batch's runs execute.
#[derive(Clone, Debug, Default)]
pub enum Workers {
    /// On a rayon pool of `jobs` threads in this process.
    #[default]
    Threads,
    /// In `jobs` worker processes, each started as `command` (a program and its
    /// arguments: the `roboloop` binary with `batch --serve-worker` and the batch's own
    /// scenarios, seeds, sweep, backend, recording and folder) and fed one run at a time
    /// on its standard input ([`serve_worker`]). On a software rasterizer this is what
    /// lets runs render in parallel: Mesa's llvmpipe has one rasterizer per process,
    /// which every GL context of the process takes under one lock. A worker that dies
    /// (a crash in a driver) costs the run it was on, recorded as an `error`, and is
    /// started again for the next.
    Processes {
        /// The program, then its arguments.
        command: Vec<std::ffi::OsString>,
    },
}

/// Runs `todo` with `workers`, appending each record to `results` as it finishes.
fn run_all(
    plan: &BatchPlan,
    options: BatchOptions,
    out_dir: &Path,
    todo: &[(usize, usize, RunKey)],
    results: &mut ResultsFile,
    workers: &Workers,
) -> Result<(), Error> {
    let bar = ProgressBar::new(todo.len() as u64);
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} runs, ETA {eta} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let (sender, receiver) = mpsc::channel::<RunRecord>();
    if let Workers::Processes { command } = workers {
        let next = std::sync::atomic::AtomicUsize::new(0);
        let write_error = std::thread::scope(|scope| {
            for _ in 0..options.jobs.max(1).min(todo.len()) {
                let (tx, next) = (sender.clone(), &next);
                scope.spawn(move || {
                    let mut worker = WorkerProcess::new(command);
                    loop {
                        let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        let Some((si, ci, key)) = todo.get(i) else {
                            break;
                        };
                        let name = &plan.scenarios[*si].1.name;
                        let start = Instant::now();
                        let record = worker
                            .run(*si, *ci, key)
                            .unwrap_or_else(|reason| error_record(key, name, reason, start));
                        if tx.send(record).is_err() {
                            break;
                        }
                    }
                    worker.finish();
                });
            }
            drop(sender);
            collect(receiver, results, &bar)
        });
        bar.finish_and_clear();
        return write_error.map_or(Ok(()), Err);
    }
    let mut write_error = None;
    // A scoped pool: its threads are joined (thread-locals destroyed) before this returns.
    // With a plain pool they could still be exiting when the process does, and Mesa's GL
    // driver then crashed in its exit handlers (measured: SIGABRT "double free" or
    // SIGSEGV after the summary, in 1 of ~8 test runs of three concurrent batches).
    let pooled = rayon::ThreadPoolBuilder::new()
        .num_threads(options.jobs.max(1))
        .build_scoped(rayon::ThreadBuilder::run, |pool| {
            std::thread::scope(|scope| {
                scope.spawn(|| {
                    pool.install(|| {
                        todo.par_iter().for_each_with(sender, |tx, (si, ci, key)| {
                            let _ = tx.send(one_run(plan, *si, *ci, key, options, out_dir));
                        });
                    });
                });
                write_error = collect(receiver, results, &bar);
            });
        });
    pooled.map_err(|e| Error::Unsupported(format!("thread pool: {e}")))?;
    bar.finish_and_clear();
    write_error.map_or(Ok(()), Err)
}

/// Appends each record from `receiver` to `results` as it comes, until every sender is
/// gone; the first write error, if any (the records are kept in memory all the same).
fn collect(
    receiver: mpsc::Receiver<RunRecord>,
    results: &mut ResultsFile,
    bar: &ProgressBar,
) -> Option<Error> {
    let mut write_error = None;
    let (mut finished, mut successes) = (0u64, 0u64);
    for record in receiver {
        finished += 1;
        successes += u64::from(record.outcome == Outcome::Success);
        if write_error.is_none()
            && let Err(e) = results.append(&record)
        {
            write_error = Some(e);
        }
        results.records.push(record);
        bar.set_message(format!(
            "{:.0} % success",
            100.0 * successes as f64 / finished as f64
        ));
        bar.inc(1);
    }
    write_error
}

/// The line a worker writes before each record on its standard output (anything else
/// there is passed over).
const RECORD_TAG: &str = "roboloop-record ";

/// One worker process of [`Workers::Processes`], started on first use and again after
/// it dies.
struct WorkerProcess<'a> {
    command: &'a [std::ffi::OsString],
    child: Option<(
        std::process::Child,
        std::process::ChildStdin,
        std::io::BufReader<std::process::ChildStdout>,
    )>,
}

impl<'a> WorkerProcess<'a> {
    fn new(command: &'a [std::ffi::OsString]) -> Self {
        Self {
            command,
            child: None,
        }
    }

    /// Runs one run in the worker and returns its record, or why there is none.
    fn run(&mut self, si: usize, ci: usize, key: &RunKey) -> Result<RunRecord, String> {
        use std::io::{BufRead, Write};
        if self.child.is_none() {
            let (program, args) = self
                .command
                .split_first()
                .ok_or("an empty worker command")?;
            let mut child = std::process::Command::new(program)
                .args(args)
                .stdin(std::process::Stdio::piped())
                .stdout(std::process::Stdio::piped())
                .spawn()
                .map_err(|e| format!("starting a worker process {}: {e}", program.display()))?;
            let (stdin, stdout) = child
                .stdin
                .take()
                .zip(child.stdout.take())
                .ok_or("a worker process without pipes")?;
            self.child = Some((child, stdin, std::io::BufReader::new(stdout)));
        }
        let Some((_, stdin, stdout)) = self.child.as_mut() else {
            return Err("no worker process".into());
        };
        let sent = writeln!(stdin, "{si} {ci} {}", key.seed).and_then(|()| stdin.flush());
        let mut line = String::new();
        loop {
            line.clear();
            let read = if sent.is_ok() {
                stdout.read_line(&mut line)
            } else {
                Ok(0)
            };
            match read {
                Ok(0) | Err(_) => {
                    let status = self.child.take().map(|(mut c, stdin, _)| {
                        drop(stdin);
                        c.wait().map_or_else(|e| e.to_string(), |s| s.to_string())
                    });
                    return Err(format!(
                        "the worker process ended during this run ({})",
                        status.unwrap_or_default()
                    ));
                }
                Ok(_) => {
                    if let Some(json) = line.trim_end().strip_prefix(RECORD_TAG) {
                        return serde_json::from_str(json)
                            .map_err(|e| format!("the worker's record does not parse: {e}"));
                    }
                }
            }
        }
    }

    /// Closes the worker's input (it exits) and waits for it.
    fn finish(self) {
        if let Some((mut child, stdin, _)) = self.child {
            drop(stdin);
            let _ = child.wait();
        }
    }
}

/// A worker process's loop ([`Workers::Processes`]): reads `SCENARIO CONFIG SEED` lines
/// (indices into `plan` and a seed) from `input`, runs each, and writes its record as
/// one JSON line, tagged, to `output`, until the input ends.
pub fn serve_worker(
    plan: &BatchPlan,
    options: BatchOptions,
    out_dir: &Path,
    input: impl std::io::BufRead,
    mut output: impl std::io::Write,
) -> Result<(), Error> {
    let io = |source: std::io::Error| Error::Io {
        path: "<worker pipe>".into(),
        source,
    };
    for line in input.lines() {
        let line = line.map_err(io)?;
        let fields: Vec<&str> = line.split_whitespace().collect();
        let parsed = match fields.as_slice() {
            [si, ci, seed] => si
                .parse::<usize>()
                .ok()
                .zip(ci.parse::<usize>().ok())
                .zip(seed.parse::<u64>().ok())
                .filter(|((si, ci), _)| *si < plan.scenarios.len() && *ci < plan.configs.len()),
            _ => None,
        };
        let Some(((si, ci), seed)) = parsed else {
            return Err(Error::Unsupported(format!(
                "a batch worker's input line '{line}' is not SCENARIO CONFIG SEED of its plan"
            )));
        };
        let key = RunKey {
            scenario: plan.scenarios[si].0.display().to_string(),
            config: plan.configs[ci].label.clone(),
            seed,
        };
        let record = one_run(plan, si, ci, &key, options, out_dir);
        let json = serde_json::to_string(&record).map_err(|e| io(e.into()))?;
        writeln!(output, "{RECORD_TAG}{json}").map_err(io)?;
        output.flush().map_err(io)?;
    }
    Ok(())
}

/// The file name of a run's recording: scenario name, a digest of the configuration
/// (when there is one) and the seed.
fn recording_name(key: &RunKey, scenario_name: &str) -> String {
    use sha2::{Digest, Sha256};
    if key.config.is_empty() {
        format!("{scenario_name}-seed{}.mcap", key.seed)
    } else {
        let d = Sha256::digest(key.config.as_bytes());
        let tag: String = d[..4].iter().map(|b| format!("{b:02x}")).collect();
        format!("{scenario_name}-{tag}-seed{}.mcap", key.seed)
    }
}

/// Writes `dir/summary.json` atomically.
pub fn write_summary(summary: &Summary, dir: &Path) -> Result<(), Error> {
    let path = dir.join("summary.json");
    let json = serde_json::to_vec_pretty(summary).map_err(|e| Error::Io {
        path: path.clone(),
        source: e.into(),
    })?;
    write_atomic(&path, &json)
}

fn one_run(
    plan: &BatchPlan,
    si: usize,
    ci: usize,
    key: &RunKey,
    options: BatchOptions,
    out_dir: &Path,
) -> RunRecord {
    let start = Instant::now();
    let name = plan.scenarios[si].1.name.clone();
    let attempt = catch_unwind(AssertUnwindSafe(|| -> Result<_, Error> {
        let model = plan.model(si, ci, key.seed)?;
        let state = RunState::initial(&model)?;
        let recorder = if options.record {
            let dir = out_dir.join("recordings");
            std::fs::create_dir_all(&dir).map_err(|source| Error::Io {
                path: dir.clone(),
                source,
            })?;
            vec![Recorder::create(
                &dir.join(recording_name(key, &name)),
                &model,
            )?]
        } else {
            Vec::new()
        };
        Ok(simulate_recorded(&model, state, options.backend, std::io::sink(), recorder)?.0)
    }));
    let failed = |reason: String| error_record(key, &name, reason, start);
    match attempt {
        Ok(Ok(report)) => RunRecord {
            key: key.clone(),
            scenario_name: name.clone(),
            outcome: report.outcome,
            reason: report.reason,
            metrics: report.metrics,
            sim_time_secs: report.sim_time_secs,
            wall_time_secs: report.wall_time_secs,
            trace_sha256: report.trace_sha256,
        },
        Ok(Err(e)) => failed(e.to_string()),
        Err(panic) => {
            let message = panic
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_else(|| "unknown panic".into());
            failed(format!("panicked: {message}"))
        }
    }
}

/// The record of a run that ended in an error (no report).
fn error_record(key: &RunKey, name: &str, reason: String, start: Instant) -> RunRecord {
    RunRecord {
        key: key.clone(),
        scenario_name: name.to_string(),
        outcome: Outcome::Error,
        reason,
        metrics: Default::default(),
        sim_time_secs: 0.0,
        wall_time_secs: start.elapsed().as_secs_f64(),
        trace_sha256: String::new(),
    }
}
