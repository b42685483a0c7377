//! `roboloop plot`: the figures of a run or batch folder.

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

/// Draw the figures of a run folder (from `run --out DIR`: trajectory over the map,
/// steering-angle change, a quadrotor's track over the road, an arm's peg and force)
/// or of a batch folder (from `batch --out DIR`: success rates with Wilson 95 %
/// intervals), as PNG and SVG.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The run or batch output folder.
    dir: PathBuf,
    /// Folder for the figures [default: DIR/figures].
    #[arg(long)]
    out: Option<PathBuf>,
    /// Draw a batch folder without the lines of its runs.jsonl that are not records
    /// (each named on stderr) instead of failing on them.
    #[arg(long)]
    skip_corrupt: bool,
}

/// Draws them.
pub fn execute(args: Args) -> anyhow::Result<ExitCode> {
    let Args {
        dir,
        out,
        skip_corrupt,
    } = args;
    let options = roboloop::tools::plot::PlotOptions { skip_corrupt };
    let out = out.unwrap_or_else(|| dir.join("figures"));
    // The error's text already ends with its cause (`FILE: why`); `{:#}` would
    // print the cause a second time.
    let plotted = roboloop::tools::plot::plot_with(&dir, &out, options)
        .map_err(|e| anyhow::anyhow!(e.to_string()))?;
    for note in &plotted.notes {
        eprintln!("note: {note}");
    }
    let mut stdout = std::io::stdout().lock();
    for file in &plotted.files {
        let _ = writeln!(stdout, "wrote {}", file.display());
    }
    Ok(ExitCode::SUCCESS)
}
