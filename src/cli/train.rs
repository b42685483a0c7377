//! `roboloop train`: a segmentation model trained on a dataset.

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;

/// Train a segmentation model on a dataset (Adam 1e-3, balanced cross-entropy), with a
/// checkpoint after each epoch next to the output (FILE.ckpt.safetensors).
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Dataset folder (from `roboloop dataset`); repeat to train on several.
    #[arg(long, required = true)]
    data: Vec<PathBuf>,
    /// binary_segnet, real_segnet, irdc (IRDC-Net-like baseline), irdc_net (IRDC-Net as
    /// published), segnet (max-unpooling decoder), fcn32s, fcn16s, fcn8s, deeplabv3plus
    /// or edrsnet (trained with its edge-aware loss).
    #[arg(long, default_value = "binary_segnet")]
    arch: String,
    /// Base width in channels.
    #[arg(long, default_value_t = 16)]
    width: usize,
    /// Epochs in total.
    #[arg(long, default_value_t = 10)]
    epochs: usize,
    /// Seed of weights, order and augmentation.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Threads [default: one per core].
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Images per step.
    #[arg(long, default_value_t = 8)]
    batch: usize,
    /// Steps per epoch at most.
    #[arg(long)]
    max_steps: Option<usize>,
    /// Extra weight on the negative class's cross-entropy, on top of the balanced
    /// weights: above 1, a negative pixel taken for positive (for the floor task, an
    /// obstacle taken for floor) costs that many times more. 1 is the seeds' loss.
    #[arg(long, default_value_t = 1.0)]
    negative_weight: f32,
    /// Learning-rate schedule: constant (Adam at --lr throughout, as in the seeds) or
    /// cosine (annealed from --lr to 0 over the run).
    #[arg(long, default_value = "constant")]
    lr_schedule: String,
    /// Adam's learning rate (the seeds' 1e-3); for fine-tuning with --init, smaller.
    #[arg(long, default_value_t = 1e-3)]
    lr: f32,
    /// Fine-tune: start from this trained model's weights (same --arch and --width)
    /// instead of seeded random ones, with a fresh optimiser.
    #[arg(long)]
    init: Option<PathBuf>,
    /// Continue from the checkpoint next to --out if it exists.
    #[arg(long)]
    resume: bool,
    /// The model file to write (.safetensors).
    #[arg(long)]
    out: PathBuf,
}

/// Trains it.
pub fn execute(args: Args) -> anyhow::Result<ExitCode> {
    let Args {
        data,
        arch,
        width,
        epochs,
        seed,
        threads,
        batch,
        max_steps,
        negative_weight,
        lr_schedule,
        lr,
        init,
        resume,
        out,
    } = args;
    let schedule =
        roboloop_perception::segnet::LrSchedule::from_name(&lr_schedule).with_context(|| {
            format!("--lr-schedule: unknown schedule '{lr_schedule}' (constant, cosine)")
        })?;
    let arch = roboloop_perception::segnet::Arch::from_name(&arch).with_context(|| {
        let names: Vec<_> = roboloop_perception::segnet::Arch::ALL
            .iter()
            .map(|a| a.name())
            .collect();
        format!(
            "--arch: unknown architecture '{arch}' ({})",
            names.join(", ")
        )
    })?;
    let mut data = data.into_iter();
    let first = data.next().context("--data: no dataset folder given")?;
    let options = roboloop::tools::learn::TrainOptions {
        data: first,
        more_data: data.collect(),
        arch,
        width,
        epochs,
        seed,
        threads,
        batch_size: batch,
        max_steps_per_epoch: max_steps,
        negative_weight,
        schedule,
        out: out.clone(),
        resume,
        init,
        learning_rate: lr,
    };
    let trained = roboloop::tools::learn::run_train(&options)?;
    let last = trained.history.last();
    let _ = writeln!(
        std::io::stdout(),
        "wrote {} ({} epochs; val IoU {})",
        out.display(),
        trained.history.len(),
        last.and_then(|s| s.val.iou_positive())
            .map_or("-".into(), |v| format!("{v:.4}"))
    );
    Ok(ExitCode::SUCCESS)
}
