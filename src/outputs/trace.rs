//! `trace.csv`: the time series of every robot's pose, commands and odometry.
//!
//! Numbers are written with Rust's shortest round-trip formatting, so equal bits give
//! equal text and the file's digest is a determinism check. The file is written under a
//! temporary name and renamed into place when the run ends, so an interrupted run never
//! leaves a half-written `trace.csv`.

use std::fmt::Write as _;
use std::io::Write;

use sha2::{Digest, Sha256};

use crate::each_kind;
use crate::engine::model::Model;
use crate::engine::state::RunState;
use crate::robots::Robot;

/// Formats trace rows and hashes them; the bytes go to any `Write`.
pub struct TraceWriter<W: Write> {
    out: W,
    line: String,
    hasher: Sha256,
    values: Vec<f64>,
}

impl<W: Write> TraceWriter<W> {
    /// A writer that first emits the header for `model`'s robots.
    pub fn new(model: &Model, out: W) -> std::io::Result<Self> {
        let mut writer = Self {
            out,
            line: String::with_capacity(512),
            hasher: Sha256::new(),
            values: Vec::with_capacity(64),
        };
        writer.line.push_str("t_secs");
        for r in &model.robots {
            let columns = each_kind!(model r, |m| m.trace_columns());
            for c in columns {
                let _ = write!(writer.line, ",{}.{c}", r.name());
            }
        }
        writer.emit()?;
        Ok(writer)
    }

    /// Appends the row for the current state.
    pub fn row(&mut self, model: &Model, state: &RunState) -> std::io::Result<()> {
        let _ = write!(self.line, "{}", state.time_secs(model));
        self.values.clear();
        for (r, st) in model.robots.iter().zip(&state.robots) {
            each_kind!(r, st, |m, s| m.trace_values(s, &state.world, &mut self.values), else ());
        }
        for v in &self.values {
            let _ = write!(self.line, ",{v}");
        }
        self.emit()
    }

    fn emit(&mut self) -> std::io::Result<()> {
        self.line.push('\n');
        self.hasher.update(self.line.as_bytes());
        self.out.write_all(self.line.as_bytes())?;
        self.line.clear();
        Ok(())
    }

    /// Flushes and returns the sink and the SHA-256 of everything written, hex.
    pub fn finish(mut self) -> std::io::Result<(W, String)> {
        self.out.flush()?;
        let digest = self.hasher.finalize();
        let hex = digest.iter().map(|b| format!("{b:02x}")).collect();
        Ok((self.out, hex))
    }
}
