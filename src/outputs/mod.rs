//! What a run writes: [`report`] (`report.json`, atomic writes), [`trace`]
//! (`trace.csv`, the determinism digest) and [`record`] (MCAP for Foxglove).

pub mod record;
pub mod report;
pub mod trace;
