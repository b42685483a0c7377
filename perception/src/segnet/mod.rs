//! Binary segmentation networks: training in f32 and XNOR-popcount inference.
//!
//! What it does: builds Binary-SegNet (binary-segnet-mobile-robot.txt), its real-valued
//! twin, an IRDC-Net-like baseline and IRDC-Net as published (irdc-net-mobile-robot.txt),
//! SegNet and FCN-32s/16s/8s (the networks of indoor-segmentation-navigation.txt's Model-1
//! and Model-2), DeepLabv3+-lite (peg-in-hole-segmentation.txt) and EDRSNet
//! (edrsnet-uav-road-following.txt); trains them with Adam and balanced cross-entropy
//! (EDRSNet: its edge-aware Dice + focal loss) on in-memory (RGB, [`Mask`](crate::Mask))
//! pairs; saves and
//! loads them as safetensors; and runs Binary-SegNet through a bit-packed engine whose
//! binary convolutions are XNOR + popcount with runtime CPU dispatch.
//! What it does not do: read datasets from disk, draw progress bars, or render frames (the
//! root package wires those).
//!
//! Layout, stage by stage:
//! - [`tensor`], [`matmul`], [`param`]: NCHW storage, GEMM, the named parameter store.
//! - [`layers`]: conv (real and binary, im2col + GEMM; dilated), depthwise conv (dilated),
//!   transposed conv, batch norm, tanh, ReLU6, ReLU, sign/STE, pooling and max-unpooling,
//!   bilinear resizing, padding and cropping, concat; each with a backward pass.
//! - [`models`]: the architectures behind [`Model`].
//! - [`loss`]: balanced cross-entropy (IRDC-Net Eq. 1); EDRSNet's edge-aware loss and
//!   edge target; [`LossKind`], which of them a run minimises.
//! - [`data`]: the in-memory [`Dataset`] and the seeds' augmentations ([`Augment`]).
//! - [`adam`], [`mod@train`]: the optimiser and the training loop ([`train()`]), with
//!   checkpoints and its determinism guarantee.
//! - [`io`]: safetensors save/load with architecture, shape and version checks.
//! - [`engine`]: the folded, bit-packed XNOR-popcount inference [`Engine`], its
//!   runtime-dispatched kernels ([`KernelPath`]) and the plain reference it must match.

pub mod adam;
pub mod data;
pub mod engine;
pub mod error;
pub mod io;
pub mod layers;
pub mod loss;
pub mod matmul;
pub mod models;
pub mod param;
pub mod tensor;
pub mod train;

pub use adam::Adam;
pub use data::{Augment, Dataset, Sample, synthetic_floor_scene};
pub use engine::fold::FoldedNet;
pub use engine::reference::reference_logit_diff;
pub use engine::{Engine, KernelPath};
pub use error::{Result, SegnetError};
pub use io::FORMAT_VERSION;
pub use loss::LossKind;
pub use models::{Arch, Model, ModelConfig};
pub use param::{Param, ParamId, ParamStore};
pub use tensor::Tensor;
pub use train::{
    Checkpoint, Control, EpochStats, LrSchedule, Progress, TrainConfig, TrainedModel, evaluate,
    train,
};
