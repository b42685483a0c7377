//! `roboloop train` and `roboloop eval`: the segmentation models trained on a rendered
//! dataset, and the paper-style comparison table (binary-segnet-mobile-robot.txt Tables
//! 3-5).
//!
//! Training determinism (from `perception`'s trainer): the same dataset, arguments and
//! seed give bit-identical weights from run to run, for any thread count, on the same CPU
//! and build; resuming from a checkpoint gives the same weights as an uninterrupted run.

use std::path::{Path, PathBuf};
use std::time::Instant;

use indicatif::{ProgressBar, ProgressStyle};
use roboloop_perception::segnet::{
    Arch, Checkpoint, Control, LrSchedule, Model, ModelConfig, Progress, TrainConfig, TrainedModel,
    train,
};
use roboloop_perception::{Confusion, Mask};
use serde::Serialize;

use crate::error::Error;
use crate::outputs::report::write_atomic;
use crate::robots::segmentation::{LoadedModel, Segmenter, load_shared};
use crate::tools::dataset;

/// What `roboloop train` was asked.
#[derive(Clone, Debug)]
pub struct TrainOptions {
    /// The dataset directory (from `roboloop dataset`).
    pub data: PathBuf,
    /// More dataset directories whose pairs (and validation pairs) are added to `data`'s.
    pub more_data: Vec<PathBuf>,
    /// The architecture.
    pub arch: Arch,
    /// Base width in channels.
    pub width: usize,
    /// Epochs in total.
    pub epochs: usize,
    /// Seed of weights, order and augmentation.
    pub seed: u64,
    /// Training threads (0: one per core).
    pub threads: usize,
    /// Images per step.
    pub batch_size: usize,
    /// Optimiser steps per epoch at most.
    pub max_steps_per_epoch: Option<usize>,
    /// Extra weight on the negative class's cross-entropy (1: the seeds' balanced loss).
    pub negative_weight: f32,
    /// The learning rate's schedule (constant: the seeds' Adam at 1e-3 throughout).
    pub schedule: LrSchedule,
    /// Where the model goes; the checkpoint goes next to it (`.ckpt.safetensors`).
    pub out: PathBuf,
    /// Continue from the checkpoint next to `out` if there is one.
    pub resume: bool,
    /// Start from this trained model's weights (fine-tuning) instead of seeded ones.
    pub init: Option<PathBuf>,
    /// Adam's (initial) learning rate.
    pub learning_rate: f32,
}

/// The checkpoint file kept next to a model file.
pub fn checkpoint_path(out: &Path) -> PathBuf {
    out.with_extension("ckpt.safetensors")
}

fn model_err(path: &Path) -> impl FnOnce(roboloop_perception::segnet::SegnetError) -> Error + '_ {
    move |source| Error::Model {
        path: path.to_path_buf(),
        source,
    }
}

/// Trains a model on a dataset, saving a checkpoint after each epoch and the model at the
/// end (both atomically). Returns the trained model.
pub fn run_train(options: &TrainOptions) -> Result<TrainedModel, Error> {
    // The output's folder first: a missing one must not cost an epoch of training.
    if let Some(dir) = options.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|source| Error::Io {
            path: dir.to_path_buf(),
            source,
        })?;
    }
    let mut loaded = dataset::load(&options.data)?;
    for dir in &options.more_data {
        loaded.append(dataset::load(dir)?).map_err(model_err(dir))?;
    }
    // The protocol: the reserved test block scores a model, it never trains one.
    if loaded.manifest.frames.iter().any(|f| f.split == "test") {
        return Err(Error::Unsupported(format!(
            "{}: the dataset holds pairs from the reserved test block; train on the train \
             and validation blocks (docs/protocol.md)",
            options.data.display()
        )));
    }
    let model = ModelConfig::for_arch(options.arch, options.width);
    let mut config = TrainConfig::new(model, options.epochs, options.seed);
    config.threads = options.threads;
    config.batch_size = options.batch_size;
    config.max_steps_per_epoch = options.max_steps_per_epoch;
    config.negative_weight = options.negative_weight;
    config.schedule = options.schedule;
    config.learning_rate = options.learning_rate;
    config.validation = Some(loaded.validation.clone());
    if let Some(path) = &options.init {
        config.init = Some(Model::load(path, Some(&model)).map_err(model_err(path))?);
    }
    let ckpt = checkpoint_path(&options.out);
    if options.resume && ckpt.exists() {
        let c = Checkpoint::load(&ckpt).map_err(model_err(&ckpt))?;
        eprintln!(
            "resuming from {} after epoch {}",
            ckpt.display(),
            c.epochs_done
        );
        config.resume = Some(c);
    }
    let train_count = loaded.data.samples.len() - loaded.validation.len();
    let steps_per_epoch = train_count
        .div_ceil(options.batch_size.max(1))
        .min(options.max_steps_per_epoch.unwrap_or(usize::MAX));
    let done = config.resume.as_ref().map_or(0, |c| c.epochs_done);
    let bar = ProgressBar::new(((options.epochs.saturating_sub(done)) * steps_per_epoch) as u64);
    bar.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} steps, ETA {eta} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let mut save_error = None;
    let mut last_iou = None;
    let started = Instant::now();
    let trained = train(&config, &loaded.data, |p| match p {
        Progress::Step {
            epoch, step, loss, ..
        } => {
            bar.inc(1);
            let iou = last_iou.map_or("-".to_string(), |v: f64| format!("{v:.4}"));
            bar.set_message(format!(
                "epoch {epoch} step {step} loss {loss:.4} val IoU {iou}"
            ));
            Control::Continue
        }
        Progress::Epoch { stats, checkpoint } => {
            last_iou = stats.val.iou_positive();
            let line = format!(
                "epoch {:>3}: train loss {:.4}, val IoU {}, Dice {}, accuracy {} ({:.0} s)",
                stats.epoch,
                stats.train_loss,
                fmt(stats.val.iou_positive()),
                fmt(stats.val.dice_positive()),
                fmt(stats.val.pixel_accuracy()),
                started.elapsed().as_secs_f64()
            );
            if bar.is_hidden() {
                eprintln!("{line}");
            } else {
                bar.println(line);
            }
            match checkpoint
                .to_safetensors()
                .map_err(model_err(&ckpt))
                .and_then(|b| write_atomic(&ckpt, &b))
            {
                Ok(()) => Control::Continue,
                Err(e) => {
                    save_error = Some(e);
                    Control::Stop
                }
            }
        }
    })
    .map_err(model_err(&options.data))?;
    bar.finish_and_clear();
    if let Some(e) = save_error {
        return Err(e);
    }
    let bytes = trained
        .model
        .to_safetensors()
        .map_err(model_err(&options.out))?;
    write_atomic(&options.out, &bytes)?;
    Ok(trained)
}

fn fmt(v: Option<f64>) -> String {
    v.map_or("-".into(), |v| format!("{v:.4}"))
}

/// One row of the evaluation table.
#[derive(Clone, Debug, Serialize)]
pub struct EvalRow {
    /// The model file.
    pub model: String,
    /// Its architecture.
    pub arch: String,
    /// Its base width.
    pub width: usize,
    /// Frames scored.
    pub frames: usize,
    /// Pixel accuracy.
    pub accuracy: f64,
    /// IoU of the positive class.
    pub iou: f64,
    /// Dice of the positive class.
    pub dice: f64,
    /// Mean IoU over both classes.
    pub miou: f64,
    /// Mean over the frames of the boundary F1 score (BFScore) at 0.75 % of the image
    /// diagonal.
    pub bf_score: f64,
    /// Wall time to read, check and prepare the model file, milliseconds.
    pub load_ms: f64,
    /// Median wall time per frame on one thread, milliseconds.
    pub latency_ms: f64,
    /// Frames per second on one thread (from the mean time).
    pub throughput_fps: f64,
    /// Trainable parameters.
    pub parameters: usize,
    /// Bytes of the weights as inference stores them (1 bit per binary weight).
    pub size_bytes: usize,
    /// Bytes of the model file.
    pub file_bytes: u64,
}

/// Scores each model on every pair of the dataset in `data` (only those of `split`,
/// e.g. "val", when given) and times it on one thread.
pub fn run_eval(
    models: &[PathBuf],
    data: &Path,
    split: Option<&str>,
) -> Result<Vec<EvalRow>, Error> {
    let mut loaded = dataset::load(data)?;
    if let Some(split) = split {
        let keep: Vec<bool> = loaded
            .manifest
            .frames
            .iter()
            .map(|f| f.split == split)
            .collect();
        let samples: Vec<_> = std::mem::take(&mut loaded.data.samples)
            .into_iter()
            .zip(keep)
            .filter_map(|(s, k)| k.then_some(s))
            .collect();
        if samples.is_empty() {
            return Err(Error::Unsupported(format!(
                "{}: no pair of split '{split}'",
                data.display()
            )));
        }
        loaded.data.samples = samples;
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .map_err(|e| Error::Unsupported(format!("thread pool: {e}")))?;
    models
        .iter()
        .map(|path| {
            let t = Instant::now();
            let m = load_shared(path)?;
            let load_ms = t.elapsed().as_secs_f64() * 1e3;
            let mut row = pool.install(|| eval_one(&m, &loaded.data))?;
            row.load_ms = load_ms;
            Ok(row)
        })
        .collect()
}

fn eval_one(
    m: &LoadedModel,
    data: &roboloop_perception::segnet::Dataset,
) -> Result<EvalRow, Error> {
    let (w, h) = (data.width, data.height);
    let mut seg = Segmenter::new(m, w, h)?;
    let mut mask = Mask::new(w, h);
    let mut total = Confusion::default();
    let mut times = Vec::with_capacity(data.samples.len());
    let mut rgba = Vec::new();
    let tolerance = roboloop_perception::boundary_score::default_tolerance_px(w, h);
    let mut bf_sum = 0.0;
    // One untimed frame first: buffers are sized and caches warm.
    if let Some(s) = data.samples.first() {
        to_rgba(&s.rgb, &mut rgba);
        seg.segment(&rgba, w, h, &mut mask)?;
    }
    for s in &data.samples {
        to_rgba(&s.rgb, &mut rgba);
        let t = Instant::now();
        seg.segment(&rgba, w, h, &mut mask)?;
        times.push(t.elapsed().as_secs_f64() * 1e3);
        total.add_masks(&mask, &s.label)?;
        bf_sum += roboloop_perception::bf_score(&mask, &s.label, tolerance)?;
    }
    let mean = times.iter().sum::<f64>() / times.len().max(1) as f64;
    times.sort_by(f64::total_cmp);
    let median = times.get(times.len() / 2).copied().unwrap_or(f64::NAN);
    let size_bytes = m.folded().map_or(m.parameters * 4, |f| f.size_bytes());
    Ok(EvalRow {
        model: m.path.display().to_string(),
        arch: m.config.arch.name().into(),
        width: m.config.width,
        frames: data.samples.len(),
        accuracy: total.pixel_accuracy().unwrap_or(f64::NAN),
        iou: total.iou_positive().unwrap_or(f64::NAN),
        dice: total.dice_positive().unwrap_or(f64::NAN),
        miou: total.mean_iou().unwrap_or(f64::NAN),
        bf_score: bf_sum / data.samples.len().max(1) as f64,
        load_ms: f64::NAN,
        latency_ms: median,
        throughput_fps: 1e3 / mean,
        parameters: m.parameters,
        size_bytes,
        file_bytes: std::fs::metadata(&m.path).map(|md| md.len()).unwrap_or(0),
    })
}

fn to_rgba(rgb: &[u8], out: &mut Vec<u8>) {
    out.clear();
    for px in rgb.chunks_exact(3) {
        out.extend_from_slice(px);
        out.push(255);
    }
}

/// The evaluation table as text.
pub fn eval_table(rows: &[EvalRow]) -> String {
    let mut s = format!(
        "{:<40} {:<14} {:>5} {:>8} {:>7} {:>7} {:>7} {:>7} {:>8} {:>8} {:>8} {:>9} {:>10} {:>10}\n",
        "model",
        "arch",
        "width",
        "accuracy",
        "IoU",
        "Dice",
        "mIoU",
        "BF",
        "ms/frame",
        "frames/s",
        "load ms",
        "params",
        "size B",
        "file B"
    );
    for r in rows {
        let name = Path::new(&r.model)
            .file_name()
            .map_or(r.model.clone(), |n| n.to_string_lossy().into_owned());
        s.push_str(&format!(
            "{:<40} {:<14} {:>5} {:>8.4} {:>7.4} {:>7.4} {:>7.4} {:>7.4} {:>8.3} {:>8.1} {:>8.1} {:>9} {:>10} {:>10}\n",
            name,
            r.arch,
            r.width,
            r.accuracy,
            r.iou,
            r.dice,
            r.miou,
            r.bf_score,
            r.latency_ms,
            r.throughput_fps,
            r.load_ms,
            r.parameters,
            r.size_bytes,
            r.file_bytes
        ));
    }
    s
}
