//! `roboloop merge`: the shards of a batch into one summary.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use roboloop::tools::batch::results::{RUNS_FILE, RunRecord, latest_per_key, read_runs};

/// Merge the runs.jsonl of several batch folders (shards) into OUT/runs.jsonl and
/// OUT/summary.json: the same summary an unsharded batch writes. A key in several
/// records counts with the last one, the folders taken in the order given. A line that is
/// not a record is named (FILE:LINE) on stderr; a torn last line (a batch killed
/// mid-write) is skipped, any other such line stops the merge unless --skip-corrupt.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Batch output folders.
    #[arg(required = true)]
    dirs: Vec<PathBuf>,
    /// Output folder.
    #[arg(long)]
    out: PathBuf,
    /// Merge without the corrupt lines (each still named on stderr).
    #[arg(long)]
    skip_corrupt: bool,
}

/// The records of the folders in order; every line that is not a record is named on
/// stderr, and corrupt ones are an error unless `skip_corrupt`.
fn read_all(dirs: &[PathBuf], skip_corrupt: bool) -> anyhow::Result<Vec<RunRecord>> {
    let mut records = Vec::new();
    let mut corrupt = 0;
    for dir in dirs {
        let runs = read_runs(&dir.join(RUNS_FILE))?;
        for bad in &runs.bad {
            if bad.torn {
                eprintln!("warning: {bad}: skipped, that run is not finished");
            } else if skip_corrupt {
                eprintln!("warning: {bad}: skipped (--skip-corrupt)");
            } else {
                eprintln!("error: {bad}");
            }
        }
        corrupt += runs.corrupt().len();
        records.extend(runs.records);
    }
    if corrupt > 0 && !skip_corrupt {
        anyhow::bail!(
            "{corrupt} line(s) above are not run records: nothing merged; --skip-corrupt \
             merges without them"
        );
    }
    Ok(records)
}

/// Writes the records, one line each, to `out/runs.jsonl`.
fn write_runs(records: &[RunRecord], out: &Path) -> anyhow::Result<()> {
    let mut lines = String::new();
    for r in records {
        lines.push_str(&serde_json::to_string(r)?);
        lines.push('\n');
    }
    roboloop::outputs::report::write_atomic(&out.join(RUNS_FILE), lines.as_bytes())?;
    Ok(())
}

/// Merges them.
pub fn execute(args: Args) -> anyhow::Result<ExitCode> {
    let Args {
        dirs,
        out,
        skip_corrupt,
    } = args;
    let records = read_all(&dirs, skip_corrupt)?;
    std::fs::create_dir_all(&out)?;
    // Keeps a batch from appending to OUT/runs.jsonl while it is replaced.
    let _lock = roboloop::tools::batch::FolderLock::acquire(&out)?;
    let latest: Vec<RunRecord> = latest_per_key(&records).into_iter().cloned().collect();
    write_runs(&latest, &out)?;
    let summary = roboloop::tools::batch::Summary::of(&latest);
    roboloop::tools::batch::runner::write_summary(&summary, &out)?;
    let _ = write!(std::io::stdout(), "{}", summary.table());
    Ok(ExitCode::SUCCESS)
}
