//! Training: Adam (lr 1e-3) on balanced cross-entropy (EDRSNet: on its edge-aware loss,
//! [`LossKind`]), validation IoU per epoch, checkpoints and resume.
//!
//! Input: a [`TrainConfig`] and a [`Dataset`]. Output: a [`TrainedModel`]; along the way the
//! callback sees every step's loss and, after each epoch, its [`EpochStats`] and a
//! [`Checkpoint`] it may save (I/O stays with the caller) or use to stop.
//!
//! Determinism: for the same dataset, config and seed, the weights after every step are
//! bit-identical from run to run, for any `threads`, on the same CPU and build (gemm picks
//! its kernel at run time, so another CPU may differ in the last bits). Why: the split and
//! each epoch's order come from ChaCha8 streams of the seed; each sample's augmentation
//! from its own stream (epoch, sample index), independent of scheduling; batch items run in
//! parallel but every reduction (weight gradients, batch-norm statistics) sums per-item
//! partials in item order. Resuming from the checkpoint of epoch k gives the same result as
//! an uninterrupted run (the checkpoint holds weights, running statistics and Adam moments;
//! the RNG streams depend only on the seed and epoch). `tests/segnet_training.rs` checks
//! both.

use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;

use super::adam::Adam;
use super::data::{Augment, Dataset};
use super::error::{Result, SegnetError};
use super::loss::{LossKind, edge_aware_loss, weighted_balanced_cross_entropy};
use super::models::{Arch, Model, ModelConfig, normalize_rgb};
use super::tensor::Tensor;
use crate::mask::Mask;
use crate::metrics::Confusion;

/// Everything a training run depends on.
#[derive(Clone, Debug)]
pub struct TrainConfig {
    /// Architecture and width.
    pub model: ModelConfig,
    /// Epochs to train (total, counting those a resumed checkpoint already did).
    pub epochs: usize,
    /// Images per step (8 in the training-speed measurements).
    pub batch_size: usize,
    /// Adam learning rate (1e-3 in both seeds).
    pub learning_rate: f32,
    /// Seed of every random stream (weights, split, order, augmentation).
    pub seed: u64,
    /// Worker threads (batch items in parallel); 0 = rayon's default (one per core).
    pub threads: usize,
    /// Fraction held out for validation (0.1: the seeds' 9:1 split).
    pub val_fraction: f32,
    /// Sample indices of the validation set, replacing the seeded `val_fraction` split
    /// (a dataset manifest fixes its split); every other sample trains.
    pub validation: Option<Vec<usize>>,
    /// Augmentation of training images (validation images are never augmented).
    pub augment: Augment,
    /// How the learning rate moves over the run (constant: the seeds' Adam at 1e-3).
    pub schedule: LrSchedule,
    /// Extra weight on the negative class in the balanced cross-entropy (1: the seeds'
    /// loss); see [`weighted_balanced_cross_entropy`]. Finite and positive.
    pub negative_weight: f32,
    /// Which loss (`None`: the architecture's own, [`LossKind::for_arch`]: the edge-aware
    /// loss for EDRSNet, balanced cross-entropy for every other model).
    pub loss: Option<LossKind>,
    /// Stop each epoch after this many steps (`None`: the whole training split).
    pub max_steps_per_epoch: Option<usize>,
    /// Continue from this checkpoint instead of fresh weights.
    pub resume: Option<Checkpoint>,
    /// Start from these weights (and batch-norm statistics) instead of seeded random ones,
    /// with a fresh optimiser: fine-tuning. Its architecture must be `model`'s. A
    /// `resume` checkpoint takes precedence (it holds the fine-tuned weights so far).
    pub init: Option<Model>,
}

impl TrainConfig {
    /// The loss this run minimises: `loss`, or the architecture's default.
    pub fn loss_kind(&self) -> LossKind {
        self.loss
            .unwrap_or_else(|| LossKind::for_arch(self.model.arch))
    }

    /// The seeds' settings for `model`: Adam 1e-3, batch 8, 9:1 split, augmentation on.
    pub fn new(model: ModelConfig, epochs: usize, seed: u64) -> Self {
        Self {
            model,
            epochs,
            batch_size: 8,
            learning_rate: 1e-3,
            seed,
            threads: 0,
            val_fraction: 0.1,
            validation: None,
            augment: Augment::default(),
            negative_weight: 1.0,
            loss: None,
            schedule: LrSchedule::Constant,
            max_steps_per_epoch: None,
            resume: None,
            init: None,
        }
    }
}

/// The learning rate over a run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum LrSchedule {
    /// `learning_rate` at every step.
    #[default]
    Constant,
    /// Cosine annealing to 0 over the run (Loshchilov and Hutter 2017, without restarts):
    /// `learning_rate * (1 + cos(pi t / T)) / 2` at step `t` of `T`. The last steps then
    /// settle instead of stopping at a random point of a noisy trajectory, which matters
    /// for binary weights trained through the straight-through estimator.
    Cosine,
}

impl LrSchedule {
    /// The name used on the command line.
    pub fn name(self) -> &'static str {
        match self {
            LrSchedule::Constant => "constant",
            LrSchedule::Cosine => "cosine",
        }
    }

    /// Parses [`LrSchedule::name`].
    pub fn from_name(name: &str) -> Option<Self> {
        [LrSchedule::Constant, LrSchedule::Cosine]
            .into_iter()
            .find(|s| s.name() == name)
    }

    /// The rate at step `t` of `total` for a base rate `base`.
    pub fn rate(self, base: f32, t: usize, total: usize) -> f32 {
        match self {
            LrSchedule::Constant => base,
            LrSchedule::Cosine => {
                let phase = t as f64 / total.max(1) as f64;
                (f64::from(base) * 0.5 * (1.0 + (std::f64::consts::PI * phase).cos())) as f32
            }
        }
    }
}

/// What one epoch achieved.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EpochStats {
    /// Epoch index (0-based).
    pub epoch: usize,
    /// Mean training loss over the epoch's steps.
    pub train_loss: f32,
    /// Validation counts (IoU, Dice, accuracy via [`Confusion`]); zero when no validation set.
    pub val: Confusion,
}

/// Everything needed to resume training after an epoch.
#[derive(Clone, Debug)]
pub struct Checkpoint {
    /// Weights and running statistics.
    pub model: Model,
    /// Optimiser moments and step count.
    pub adam: Adam,
    /// Epochs completed.
    pub epochs_done: usize,
    /// Per-epoch statistics so far.
    pub history: Vec<EpochStats>,
}

/// A progress report.
#[derive(Debug)]
pub enum Progress<'a> {
    /// One optimiser step finished.
    Step {
        /// Epoch (0-based).
        epoch: usize,
        /// Step within the epoch (0-based).
        step: usize,
        /// Steps in this epoch.
        steps: usize,
        /// This step's loss.
        loss: f32,
    },
    /// One epoch finished.
    Epoch {
        /// Its statistics.
        stats: &'a EpochStats,
        /// State to save for resuming.
        checkpoint: &'a Checkpoint,
    },
}

/// The callback's answer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Control {
    /// Keep training.
    Continue,
    /// Stop after this report (the model so far is returned).
    Stop,
}

/// The result of [`train`].
#[derive(Clone, Debug)]
pub struct TrainedModel {
    /// The trained network.
    pub model: Model,
    /// Per-epoch statistics.
    pub history: Vec<EpochStats>,
}

fn stream_rng(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(stream);
    rng
}

// Stream ids: 0 weights (via Model::new), 1 split, 2 + epoch order, and per-sample
// augmentation streams in the upper half.
const SPLIT_STREAM: u64 = 1;
const ORDER_STREAM: u64 = 2;
const AUGMENT_STREAM: u64 = 1 << 63;

/// Trains a model (see the module docs).
pub fn train(
    config: &TrainConfig,
    data: &Dataset,
    mut progress: impl FnMut(Progress<'_>) -> Control + Send,
) -> Result<TrainedModel> {
    data.validate()?;
    if config.batch_size == 0 {
        return Err(SegnetError::Config("batch_size must be at least 1".into()));
    }
    if !(config.learning_rate > 0.0 && config.learning_rate.is_finite()) {
        return Err(SegnetError::Config(format!(
            "learning rate {} must be positive",
            config.learning_rate
        )));
    }
    if !(config.negative_weight > 0.0 && config.negative_weight.is_finite()) {
        return Err(SegnetError::Config(format!(
            "negative-class weight {} must be positive and finite",
            config.negative_weight
        )));
    }
    if config.loss_kind() == LossKind::EdgeAware {
        if config.model.arch != Arch::Edrsnet {
            return Err(SegnetError::Config(format!(
                "the edge-aware loss needs an edge head (arch edrsnet), not {}",
                config.model.arch.name()
            )));
        }
        if config.negative_weight != 1.0 {
            return Err(SegnetError::Config(format!(
                "negative-class weight {} applies to balanced cross-entropy only",
                config.negative_weight
            )));
        }
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(config.threads)
        .build()
        .map_err(|e| SegnetError::Config(format!("thread pool: {e}")))?;
    pool.install(|| run(config, data, &mut progress))
}

fn run(
    config: &TrainConfig,
    data: &Dataset,
    progress: &mut (dyn FnMut(Progress<'_>) -> Control + Send),
) -> Result<TrainedModel> {
    let (mut model, mut adam, start, mut history) = match &config.resume {
        Some(c) => {
            if c.model.config != config.model {
                return Err(SegnetError::ArchitectureMismatch {
                    field: "resume checkpoint",
                    expected: format!("{:?}", config.model),
                    found: format!("{:?}", c.model.config),
                });
            }
            (
                c.model.clone(),
                c.adam.clone(),
                c.epochs_done,
                c.history.clone(),
            )
        }
        None => {
            let m = match &config.init {
                Some(init) if init.config != config.model => {
                    return Err(SegnetError::ArchitectureMismatch {
                        field: "initial model",
                        expected: format!("{:?}", config.model),
                        found: format!("{:?}", init.config),
                    });
                }
                Some(init) => init.clone(),
                None => Model::new(config.model, config.seed)?,
            };
            let a = Adam::new(&m.params, config.learning_rate);
            (m, a, 0, Vec::new())
        }
    };
    adam.lr = config.learning_rate;
    let (w, h) = (data.width as usize, data.height as usize);
    let (train_idx, val_idx) = match &config.validation {
        Some(val) => {
            if let Some(&bad) = val.iter().find(|&&i| i >= data.samples.len()) {
                return Err(SegnetError::Dataset(format!(
                    "validation index {bad} is out of range ({} samples)",
                    data.samples.len()
                )));
            }
            let is_val: std::collections::BTreeSet<usize> = val.iter().copied().collect();
            let train = (0..data.samples.len())
                .filter(|i| !is_val.contains(i))
                .collect();
            (train, is_val.into_iter().collect())
        }
        None => data.split(
            config.val_fraction,
            &mut stream_rng(config.seed, SPLIT_STREAM),
        ),
    };
    if train_idx.is_empty() {
        return Err(SegnetError::Dataset(
            "no training samples after the split".into(),
        ));
    }
    let mut rgb = Vec::new();
    let mut lab = Vec::new();
    let loss_kind = config.loss_kind();
    for epoch in start..config.epochs {
        let mut order = train_idx.clone();
        order.shuffle(&mut stream_rng(config.seed, ORDER_STREAM + epoch as u64));
        let mut batches: Vec<&[usize]> = order.chunks(config.batch_size).collect();
        if let Some(max) = config.max_steps_per_epoch {
            batches.truncate(max);
        }
        let steps = batches.len();
        let mut loss_sum = 0.0f64;
        for (step, batch) in batches.iter().enumerate() {
            let mut x = Tensor::zeros(batch.len(), 3, h, w);
            let mut labels = Vec::with_capacity(batch.len() * w * h);
            for (b, &i) in batch.iter().enumerate() {
                let stream = AUGMENT_STREAM | ((epoch as u64) << 32) | i as u64;
                let mut rng = stream_rng(config.seed, stream);
                config
                    .augment
                    .apply(&data.samples[i], w, h, &mut rng, &mut rgb, &mut lab);
                normalize_rgb(&rgb, w, h, x.item_mut(b));
                labels.extend_from_slice(&lab);
            }
            let logits = model.forward(&x, true);
            let (loss, grad, dedge) = match loss_kind {
                LossKind::BalancedCrossEntropy => {
                    let (loss, grad) =
                        weighted_balanced_cross_entropy(&logits, &labels, config.negative_weight);
                    (loss, grad, None)
                }
                LossKind::EdgeAware => {
                    let edge = model.edge_logits().ok_or_else(|| {
                        SegnetError::Config("the model computed no edge logits".into())
                    })?;
                    let l = edge_aware_loss(&logits, edge, &labels)?;
                    (l.loss, l.dlogits, Some(l.dedge))
                }
            };
            if !loss.is_finite() {
                return Err(SegnetError::Diverged { epoch, step, loss });
            }
            model.params.zero_grad();
            match &dedge {
                Some(dedge) => model.backward_with_edge(&grad, dedge)?,
                None => model.backward(&grad),
            }
            adam.lr = config.schedule.rate(
                config.learning_rate,
                epoch * steps + step,
                config.epochs * steps,
            );
            adam.update(&mut model.params);
            loss_sum += f64::from(loss);
            let report = Progress::Step {
                epoch,
                step,
                steps,
                loss,
            };
            if progress(report) == Control::Stop {
                return Ok(TrainedModel { model, history });
            }
        }
        let stats = EpochStats {
            epoch,
            train_loss: (loss_sum / steps.max(1) as f64) as f32,
            val: evaluate(&mut model, data, &val_idx, config.batch_size)?,
        };
        history.push(stats);
        let checkpoint = Checkpoint {
            model: model.clone(),
            adam: adam.clone(),
            epochs_done: epoch + 1,
            history: history.clone(),
        };
        let report = Progress::Epoch {
            stats: &stats,
            checkpoint: &checkpoint,
        };
        if progress(report) == Control::Stop {
            break;
        }
    }
    Ok(TrainedModel { model, history })
}

/// Eval-mode confusion counts of `model` on the samples `indices` of `data` (no
/// augmentation), in batches of `batch_size`.
pub fn evaluate(
    model: &mut Model,
    data: &Dataset,
    indices: &[usize],
    batch_size: usize,
) -> Result<Confusion> {
    let (w, h) = (data.width as usize, data.height as usize);
    let plane = w * h;
    let mut total = Confusion::default();
    let mut pred = Mask::new(data.width, data.height);
    for batch in indices.chunks(batch_size.max(1)) {
        let mut x = Tensor::zeros(batch.len(), 3, h, w);
        for (b, &i) in batch.iter().enumerate() {
            normalize_rgb(&data.samples[i].rgb, w, h, x.item_mut(b));
        }
        let logits = model.forward(&x, false);
        for (b, &i) in batch.iter().enumerate() {
            let z = logits.item(b);
            for (p, m) in pred.data.iter_mut().enumerate() {
                *m = u8::from(z[plane + p] > z[p]);
            }
            total.add_masks(&pred, &data.samples[i].label)?;
        }
    }
    Ok(total)
}
