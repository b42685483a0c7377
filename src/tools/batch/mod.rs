//! Batch runs: every (scenario, configuration, seed) of an experiment, in parallel,
//! resumable, with statistics.
//!
//! - [`plan`]: the runs of a batch (scenarios x `--set` sweep grid x seeds), in a canonical
//!   order; sharding takes a deterministic share of them.
//! - [`results`]: `runs.jsonl`, one line per finished run, appended and flushed as each run
//!   ends; a torn last line (a batch killed mid-write) or a corrupt line elsewhere is
//!   reported as `FILE:LINE` and moved into `runs.corrupt.jsonl` on resume, the valid
//!   lines around it kept; the last record of a key supersedes earlier ones.
//! - [`lock`]: `batch.lock`, one batch per folder at a time (an OS lock, gone with its
//!   process), naming the holder's pid.
//! - [`runner`]: the parallel, isolated runs, on threads or in worker processes.
//! - [`summary`]: success rates with Wilson 95 % intervals and per-metric statistics per
//!   scenario and configuration, computed from the runs sorted by key, so it does not
//!   depend on the number of jobs, the order runs finished in, or sharding.

pub mod lock;
pub mod plan;
pub mod results;
pub mod runner;
pub mod summary;

pub use lock::FolderLock;
pub use plan::{BatchPlan, RunKey, Shard, SweepAxis};
pub use results::{BadLine, ResultsFile, RunRecord, RunsText};
pub use runner::{BatchOptions, BatchOutcome, Workers, run_batch, run_batch_with, serve_worker};
pub use summary::{GroupSummary, MetricStats, Summary, wilson_interval};
