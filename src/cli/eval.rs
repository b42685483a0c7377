//! `roboloop eval`: segmentation models scored on a dataset.

use std::path::PathBuf;
use std::process::ExitCode;

/// Score segmentation models on a dataset: accuracy, IoU, Dice, mIoU, latency (median
/// ms per frame on one thread), frames/s, parameters and size.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Model files (.safetensors).
    #[arg(long = "model", required = true)]
    models: Vec<PathBuf>,
    /// Dataset folder.
    #[arg(long)]
    data: PathBuf,
    /// Score only the pairs of this split (train, val, test) [default: all].
    #[arg(long)]
    split: Option<String>,
    /// Print JSON instead of the table.
    #[arg(long)]
    json: bool,
}

/// Scores them.
pub fn execute(args: Args) -> anyhow::Result<ExitCode> {
    let Args {
        models,
        data,
        split,
        json,
    } = args;
    let rows = roboloop::tools::learn::run_eval(&models, &data, split.as_deref())?;
    super::print_json_or_table(json, &rows, || roboloop::tools::learn::eval_table(&rows))
}
