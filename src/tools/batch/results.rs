//! `runs.jsonl`: one JSON line per finished run, appended and flushed as each run ends.
//!
//! A batch killed at any moment (SIGKILL included) loses no finished run: every line is
//! written whole with one `write_all` and flushed before the next run is reported. The
//! worst case is a torn last line, which [`ResultsFile::open`] detects (no trailing
//! newline, or not valid JSON) and cuts off, so that run is simply done again.

use std::collections::BTreeMap;
use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::engine::tick::Outcome;
use crate::error::Error;
use crate::tools::batch::plan::RunKey;

/// One finished run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunRecord {
    /// Scenario file, configuration and seed.
    #[serde(flatten)]
    pub key: RunKey,
    /// The scenario's name.
    pub scenario_name: String,
    /// `success`, `failure` or `error`.
    pub outcome: Outcome,
    /// Why the run ended (or the error, or the panic message).
    pub reason: String,
    /// The report's metrics.
    pub metrics: BTreeMap<String, f64>,
    /// Simulated time, seconds.
    pub sim_time_secs: f64,
    /// Wall time of the run, seconds (not part of the summary: it varies).
    pub wall_time_secs: f64,
    /// SHA-256 of the run's trace.
    pub trace_sha256: String,
}

/// An open `runs.jsonl`: the records already in it and the file to append to.
pub struct ResultsFile {
    path: PathBuf,
    file: File,
    /// Records read at open, in file order.
    pub records: Vec<RunRecord>,
}

impl ResultsFile {
    /// Opens (or creates) `dir/runs.jsonl`, reads its records and drops a torn last line.
    pub fn open(dir: &Path) -> Result<Self, Error> {
        std::fs::create_dir_all(dir).map_err(|source| Error::Io {
            path: dir.to_path_buf(),
            source,
        })?;
        let path = dir.join("runs.jsonl");
        let io = |source| Error::Io {
            path: path.clone(),
            source,
        };
        let mut file = OpenOptions::new()
            .read(true)
            .append(true)
            .create(true)
            .open(&path)
            .map_err(io)?;
        let mut text = String::new();
        file.read_to_string(&mut text).map_err(io)?;
        let mut records = Vec::new();
        let mut good_len = 0;
        for line in text.split_inclusive('\n') {
            let parsed = line
                .strip_suffix('\n')
                .and_then(|l| serde_json::from_str::<RunRecord>(l).ok());
            match parsed {
                Some(record) => {
                    records.push(record);
                    good_len += line.len();
                }
                None => break, // torn or corrupt: this line and anything after is redone
            }
        }
        if good_len < text.len() {
            tracing::warn!(
                "{}: dropping {} bytes of a torn last record",
                path.display(),
                text.len() - good_len
            );
            file.set_len(good_len as u64).map_err(io)?;
            file.seek(SeekFrom::End(0)).map_err(io)?;
        }
        Ok(Self {
            path,
            file,
            records,
        })
    }

    /// Appends one record as a whole line and flushes it to the disk.
    pub fn append(&mut self, record: &RunRecord) -> Result<(), Error> {
        let io = |source| Error::Io {
            path: self.path.clone(),
            source,
        };
        let mut line = serde_json::to_string(record).map_err(|e| io(e.into()))?;
        line.push('\n');
        self.file.write_all(line.as_bytes()).map_err(io)?;
        self.file.sync_data().map_err(io)
    }
}

/// Reads the records of `dir/runs.jsonl` without modifying it (for `merge`); a torn last
/// line is skipped.
pub fn read_records(dir: &Path) -> Result<Vec<RunRecord>, Error> {
    let path = dir.join("runs.jsonl");
    let text = std::fs::read_to_string(&path).map_err(|source| Error::Io {
        path: path.clone(),
        source,
    })?;
    Ok(text
        .split_inclusive('\n')
        .map_while(|l| {
            l.strip_suffix('\n')
                .and_then(|l| serde_json::from_str(l).ok())
        })
        .collect())
}
