//! `roboloop merge`: the shards of a batch into one summary.

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

/// Merge the runs.jsonl of several batch folders (shards) into OUT/runs.jsonl and
/// OUT/summary.json: the same summary an unsharded batch writes.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Batch output folders.
    #[arg(required = true)]
    dirs: Vec<PathBuf>,
    /// Output folder.
    #[arg(long)]
    out: PathBuf,
}

/// Merges them.
pub fn execute(args: Args) -> anyhow::Result<ExitCode> {
    let Args { dirs, out } = args;
    let mut records = Vec::new();
    for dir in &dirs {
        records.extend(roboloop::tools::batch::results::read_records(dir)?);
    }
    records.sort_by(|a, b| a.key.cmp(&b.key));
    records.dedup_by(|a, b| a.key == b.key);
    std::fs::create_dir_all(&out)?;
    let mut lines = String::new();
    for r in &records {
        lines.push_str(&serde_json::to_string(r)?);
        lines.push('\n');
    }
    roboloop::outputs::report::write_atomic(&out.join("runs.jsonl"), lines.as_bytes())?;
    let summary = roboloop::tools::batch::Summary::of(&records);
    roboloop::tools::batch::runner::write_summary(&summary, &out)?;
    let _ = write!(std::io::stdout(), "{}", summary.table());
    Ok(ExitCode::SUCCESS)
}
