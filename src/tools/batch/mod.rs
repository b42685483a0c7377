//! Batch runs: every (scenario, configuration, seed) of an experiment, in parallel,
//! resumable, with statistics.
//!
//! - [`plan`]: the runs of a batch (scenarios x `--set` sweep grid x seeds), in a canonical
//!   order; sharding takes a deterministic share of them.
//! - [`results`]: `runs.jsonl`, one line per finished run, appended and flushed as each run
//!   ends; a torn last line (a batch killed mid-write) is detected and dropped on resume.
//! - [`runner`]: the parallel, isolated runs.
//! - [`summary`]: success rates with Wilson 95 % intervals and per-metric statistics per
//!   scenario and configuration, computed from the runs sorted by key, so it does not
//!   depend on the number of jobs, the order runs finished in, or sharding.

pub mod plan;
pub mod results;
pub mod runner;
pub mod summary;

pub use plan::{BatchPlan, RunKey, Shard, SweepAxis};
pub use results::{ResultsFile, RunRecord};
pub use runner::{BatchOptions, BatchOutcome, run_batch};
pub use summary::{GroupSummary, MetricStats, Summary, wilson_interval};
