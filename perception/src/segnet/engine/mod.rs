//! The inference engine: a folded Binary-SegNet on bit-packed activations.
//!
//! Input: an RGB u8 frame of the size the engine was built for. Output: a
//! [`Mask`](crate::Mask) (1 where class 1's logit exceeds class 0's). Stages, as in
//! [`super::models::segnet`]:
//! 1. normalise, stem conv (real, im2col + a blocked product), 2x2 max pool, tanh (pooling
//!    first: max pooling commutes with the monotone tanh, and 3/4 of the tanh evaluations
//!    go; the trained network pools after tanh, which agrees up to rounding);
//! 2. each basic block: pack sign(x) 64 channels per u64; binary conv1 with batch norm
//!    folded into per-channel sign thresholds (bits out, its tanh folded away); binary conv2
//!    to f32 (`scale acc + bias`); plus the shortcut (identity or binary 1x1 / 2);
//! 3. PSP: average-pool to 1, 2, 3, 6 bins, binary 1x1 conv, tanh, bilinear up, concat;
//!    binary 3x3 fuse conv, tanh;
//! 4. head (real 1x1 conv), logit difference, bilinear to the input size, threshold at 0.
//!
//! Layers that the model keeps real-valued (all of them in the twin, the encoder when
//! `binary_encoder` is off) run as folded f32 convolutions ([`real::RealConv`]), so the
//! same engine times the twin. Every buffer is allocated in [`Engine::new`]: a
//! Binary-SegNet frame allocates nothing (`tests/segnet_engine_alloc.rs`); the twin's
//! gemm-backed layers let gemm allocate its packing buffers (see [`real`]). One thread.
//! The output equals [`reference::reference_logit_diff`] bit for bit on every
//! [`KernelPath`].
//!
//! Files: [`fold`] (batch norm into affines), [`bits`] (packing, binary convolution,
//! thresholds), [`simd`] (XNOR-popcount kernels, dispatch), [`dense`] (the f32 product of
//! stem and head), [`real`] (real-valued convolution), [`runner`] (the [`Engine`]),
//! [`reference`] (the plain implementation it must equal).

pub mod bits;
pub mod dense;
pub mod fold;
pub mod real;
pub mod reference;
pub mod runner;
pub mod simd;

pub use runner::Engine;
pub(crate) use runner::check_frame;
pub use simd::KernelPath;
