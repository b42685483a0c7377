//! `roboloop export`: a trained Binary-SegNet (or twin) as its deployable folded file.

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use roboloop::robots::segmentation::load_shared;
use roboloop_perception::segnet::{FoldedNet, Model};

/// Fold a trained Binary-SegNet (or its real twin) into the file the engine runs: packed
/// sign bits for the binary convolutions, their batch norm folded into a per-channel
/// scale and bias (the engine's integer thresholds come from them), the real stem and
/// head in f32. It loads to bit-identical logits (checked here before it is written) and
/// goes wherever a model file does (`perception: Model(path: ...)`, `roboloop eval`). The
/// f32 model file stays what training reads.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The trained model file (.safetensors).
    model: PathBuf,
    /// Where to write the folded file.
    #[arg(long)]
    out: PathBuf,
}

/// Writes it.
pub fn execute(args: Args) -> anyhow::Result<ExitCode> {
    let model = Model::load(&args.model, None)
        .map_err(|e| anyhow::anyhow!("{}: {e}", args.model.display()))?;
    let folded = FoldedNet::from_model(&model)
        .map_err(|e| anyhow::anyhow!("{}: {e}", args.model.display()))?;
    let bytes = folded.to_safetensors(model.parameter_count())?;
    let (back, _) = FoldedNet::from_safetensors(&bytes)?;
    anyhow::ensure!(
        back == folded,
        "the folded file does not read back as written"
    );
    roboloop::outputs::report::write_atomic(&args.out, &bytes)?;
    // As a scenario would load it: through the engine's loader.
    load_shared(&args.out)?;
    let before = std::fs::metadata(&args.model).map_or(0, |m| m.len());
    let _ = writeln!(
        std::io::stdout(),
        "{} ({} bytes) -> {} ({} bytes, {:.1}x smaller)",
        args.model.display(),
        before,
        args.out.display(),
        bytes.len(),
        before as f64 / bytes.len() as f64
    );
    Ok(ExitCode::SUCCESS)
}
