//! `runs.jsonl`: one JSON line per finished run, appended and flushed as each run ends.
//!
//! A batch killed at any moment (SIGKILL included) loses no finished run: every line is
//! written whole with one `write_all` and flushed before the next run is reported. The
//! worst case is a torn last line.
//!
//! # Lines that are not records
//!
//! [`parse_runs`] sorts every line that does not parse as a [`RunRecord`] into one of two
//! kinds, each reported as `FILE:LINE`:
//!
//! - *torn*: the file's last non-blank line when it lacks its newline or does not parse,
//!   the trace of a batch killed mid-write; that run is not finished and is run again.
//! - *corrupt*: any other such line (a disk or an editor damaged it). The valid lines
//!   before and after it are records like any other.
//!
//! A last line that parses but lacks its newline is a whole record and is kept. Blank lines
//! are ignored.
//!
//! [`ResultsFile::open`] (a batch, holding the folder's [`FolderLock`]) first appends every
//! torn or corrupt line verbatim, one per line, to `runs.corrupt.jsonl` in the same folder
//! and syncs it, then rewrites `runs.jsonl` with the valid lines only (a temporary file,
//! synced, renamed over it). It rewrites rather than leaving the file and skipping the bad
//! lines on every read because: new lines must be appended after a newline, so a torn tail
//! has to leave the file anyway; `merge` and `plot`, which refuse corrupt lines unless told
//! `--skip-corrupt`, then read a clean file; and the bad lines are reported once, not on
//! every resume. Nothing is lost: the bad bytes are in `runs.corrupt.jsonl` before the
//! rename, the valid lines are copied byte for byte, and the lock keeps any other batch
//! from appending in between. A crash between the two steps leaves `runs.jsonl` as it was,
//! and the next batch sets the same lines aside again (they are then in
//! `runs.corrupt.jsonl` twice). Readers that must not modify a folder (`merge`, `plot`)
//! use [`read_runs`].
//!
//! # A key recorded twice
//!
//! The file is append-only: a run retried with `--retry-errors` leaves its `error` line in
//! place and appends the new one. The last record of a key supersedes the earlier ones
//! everywhere: in the batch's resume, the summary ([`latest_per_key`]) and `merge`.

use std::collections::BTreeMap;
use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::engine::tick::Outcome;
use crate::error::Error;
use crate::outputs::report::write_atomic;
use crate::tools::batch::lock::FolderLock;
use crate::tools::batch::plan::RunKey;

/// The results file's name in a batch folder.
pub const RUNS_FILE: &str = "runs.jsonl";
/// Where a batch keeps the lines of `runs.jsonl` that were not records.
pub const CORRUPT_FILE: &str = "runs.corrupt.jsonl";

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

/// A line of `runs.jsonl` that is not a run record.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct BadLine {
    /// The file.
    pub path: PathBuf,
    /// 1-based line number.
    pub line: usize,
    /// The line's bytes as they were, without the newline.
    pub bytes: Vec<u8>,
    /// The file's last line: a write cut short, not damage.
    pub torn: bool,
    /// Why it is not a record (the JSON parser's message).
    pub why: String,
}

impl std::fmt::Display for BadLine {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let kind = if self.torn {
            "torn last record"
        } else {
            "not a run record"
        };
        write!(
            f,
            "{}:{}: {kind} ({})",
            self.path.display(),
            self.line,
            self.why
        )
    }
}

/// What a `runs.jsonl` holds.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RunsText {
    /// The records, in file order.
    pub records: Vec<RunRecord>,
    /// The lines that are not records, in file order.
    pub bad: Vec<BadLine>,
    /// The records' lines byte for byte, each ending with a newline.
    pub clean: Vec<u8>,
}

impl RunsText {
    /// The corrupt lines (the bad lines other than a torn last one).
    pub fn corrupt(&self) -> Vec<&BadLine> {
        self.bad.iter().filter(|b| !b.torn).collect()
    }
}

/// Sorts the lines of `bytes` (the contents of `path`) into records and bad lines.
pub fn parse_runs(bytes: &[u8], path: &Path) -> RunsText {
    let mut out = RunsText::default();
    let mut last_line = 0;
    for (i, piece) in bytes.split_inclusive(|b| *b == b'\n').enumerate() {
        let (body, newline) = match piece.strip_suffix(b"\n") {
            Some(body) => (body, true),
            None => (piece, false),
        };
        if newline && body.iter().all(u8::is_ascii_whitespace) {
            continue;
        }
        last_line = i + 1;
        match serde_json::from_slice::<RunRecord>(body) {
            Ok(record) => {
                out.records.push(record);
                out.clean.extend_from_slice(body);
                out.clean.push(b'\n');
            }
            Err(e) => out.bad.push(BadLine {
                path: path.to_path_buf(),
                line: i + 1,
                bytes: body.to_vec(),
                torn: false,
                why: if newline {
                    e.to_string()
                } else {
                    format!("no trailing newline, {e}")
                },
            }),
        }
    }
    if let Some(last) = out.bad.last_mut() {
        last.torn = last.line == last_line;
    }
    out
}

/// Reads and sorts `path` (a `runs.jsonl`) without modifying it.
pub fn read_runs(path: &Path) -> Result<RunsText, Error> {
    let bytes = std::fs::read(path).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })?;
    Ok(parse_runs(&bytes, path))
}

/// The error for corrupt lines a reader was not told to skip: names each `FILE:LINE`.
pub fn corrupt_error(path: &Path, corrupt: &[&BadLine]) -> Error {
    let lines: Vec<String> = corrupt.iter().map(ToString::to_string).collect();
    Error::Io {
        path: path.to_path_buf(),
        source: std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!(
                "{} line(s) are not run records: {}; --skip-corrupt goes on without them",
                corrupt.len(),
                lines.join("; ")
            ),
        ),
    }
}

/// The last record of each key, sorted by key: the records that count.
pub fn latest_per_key(records: &[RunRecord]) -> Vec<&RunRecord> {
    let mut by_key: BTreeMap<&RunKey, &RunRecord> = BTreeMap::new();
    for r in records {
        by_key.insert(&r.key, r);
    }
    by_key.into_values().collect()
}

/// An open `runs.jsonl`: the records already in it and the file to append to, with the
/// folder's lock held until it is dropped.
pub struct ResultsFile {
    path: PathBuf,
    file: File,
    _lock: FolderLock,
    /// Records read at open, in file order.
    pub records: Vec<RunRecord>,
    /// The lines moved from `runs.jsonl` into `runs.corrupt.jsonl` at open.
    pub set_aside: Vec<BadLine>,
}

impl ResultsFile {
    /// Locks `dir` (created if needed), reads `dir/runs.jsonl` (created if needed), and
    /// moves its torn and corrupt lines into `dir/runs.corrupt.jsonl`.
    pub fn open(dir: &Path) -> Result<Self, Error> {
        std::fs::create_dir_all(dir).map_err(|source| Error::Io {
            path: dir.to_path_buf(),
            source,
        })?;
        let lock = FolderLock::acquire(dir)?;
        let path = dir.join(RUNS_FILE);
        let io = |source| Error::Io {
            path: path.clone(),
            source,
        };
        let bytes = match std::fs::read(&path) {
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Vec::new(),
            read => read.map_err(io)?,
        };
        let runs = parse_runs(&bytes, &path);
        if runs.clean != bytes {
            set_aside(dir, &runs.bad)?;
            replace(&path, &runs.clean)?;
        }
        let file = OpenOptions::new()
            .append(true)
            .create(true)
            .open(&path)
            .map_err(io)?;
        Ok(Self {
            path,
            file,
            _lock: lock,
            records: runs.records,
            set_aside: runs.bad,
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

/// Appends the bad lines verbatim to `dir/runs.corrupt.jsonl`, synced, and warns of each.
fn set_aside(dir: &Path, bad: &[BadLine]) -> Result<(), Error> {
    if bad.is_empty() {
        return Ok(());
    }
    let path = dir.join(CORRUPT_FILE);
    let io = |source| Error::Io {
        path: path.clone(),
        source,
    };
    let mut bytes = Vec::new();
    for b in bad {
        bytes.extend_from_slice(&b.bytes);
        bytes.push(b'\n');
        tracing::warn!("{b}: moved to {}", path.display());
    }
    let mut file = OpenOptions::new()
        .append(true)
        .create(true)
        .open(&path)
        .map_err(io)?;
    file.write_all(&bytes).map_err(io)?;
    file.sync_all().map_err(io)
}

/// Replaces `path` by `bytes` atomically (temporary file, sync, rename, folder sync).
fn replace(path: &Path, bytes: &[u8]) -> Result<(), Error> {
    write_atomic(path, bytes)?;
    #[cfg(unix)]
    {
        let dir = path
            .parent()
            .filter(|d| !d.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        File::open(dir)
            .and_then(|d| d.sync_all())
            .map_err(|source| Error::Io {
                path: dir.to_path_buf(),
                source,
            })?;
    }
    Ok(())
}
