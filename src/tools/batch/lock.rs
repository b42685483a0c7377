//! The lock on a batch folder: one writer of `runs.jsonl` at a time.
//!
//! `DIR/batch.lock` is locked with the operating system's advisory whole-file lock
//! ([`File::try_lock`]: `flock` on Linux and macOS, `LockFileEx` on Windows) and holds the
//! holder's process id, so a second `batch` (or a `merge` into the folder) is refused with
//! a message naming it. The operating system drops the lock when its holder exits, killed
//! or not, so a lock left by a killed batch never blocks the next one; the stale pid in the
//! file is then simply overwritten. The file is never deleted: deleting it would let two
//! processes lock two different files of the same name.
//!
//! On Windows the lock also keeps others from reading the file, so there the message says
//! the pid is unknown.

use std::fs::{File, OpenOptions, TryLockError};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Duration;

use crate::error::Error;

/// The lock file's name in a batch folder.
pub const LOCK_FILE: &str = "batch.lock";

/// A held lock on a batch folder, released when dropped (or when the process ends).
#[derive(Debug)]
pub struct FolderLock {
    _file: File,
    path: PathBuf,
}

impl FolderLock {
    /// Locks `dir` (which must exist) and writes this process's id into `dir/batch.lock`;
    /// an error naming the holder's pid when another process holds it.
    pub fn acquire(dir: &Path) -> Result<Self, Error> {
        let path = dir.join(LOCK_FILE);
        let io = |source| Error::Io {
            path: path.clone(),
            source,
        };
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(io)?;
        match file.try_lock() {
            Ok(()) => {}
            Err(TryLockError::WouldBlock) => return Err(held(&path)),
            Err(TryLockError::Error(e)) => return Err(io(e)),
        }
        file.set_len(0).map_err(io)?;
        writeln!(file, "{}", std::process::id()).map_err(io)?;
        file.sync_data().map_err(io)?;
        Ok(Self { _file: file, path })
    }

    /// The lock file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// The pid written in a lock file, waiting briefly for a holder that has just taken the
/// lock to write it.
fn holder_pid(path: &Path) -> Option<u32> {
    for _ in 0..10 {
        let pid = std::fs::read_to_string(path)
            .ok()
            .and_then(|t| t.trim().parse().ok());
        if pid.is_some() {
            return pid;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    None
}

/// The error for a folder whose lock another process holds.
fn held(path: &Path) -> Error {
    let holder = holder_pid(path).map_or_else(|| "pid unknown".to_string(), |p| format!("pid {p}"));
    let folder = path.parent().unwrap_or(path);
    Error::Io {
        path: path.to_path_buf(),
        source: std::io::Error::new(
            std::io::ErrorKind::WouldBlock,
            format!(
                "another roboloop process ({holder}) is writing into {}; wait for it to end \
                 or give another --out",
                folder.display()
            ),
        ),
    }
}
