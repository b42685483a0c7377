//! The architectures behind one [`Model`] type.
//!
//! - [`Arch::BinarySegnet`]: Binary-SegNet ([`segnet`]), binary PSP decoder, optionally a
//!   binary encoder.
//! - [`Arch::RealSegnet`]: the same topology with real-valued convolutions (the twin that
//!   measures what binarisation buys).
//! - [`Arch::Irdc`]: the IRDC-Net-like baseline ([`irdc`]).
//! - [`Arch::Segnet`]: SegNet with max-unpooling ([`unpool_segnet`]).
//! - [`Arch::Fcn32s`], [`Arch::Fcn16s`], [`Arch::Fcn8s`]: the FCNs ([`fcn`]).
//! - [`Arch::IrdcNet`]: IRDC-Net as published ([`irdc_net`]).
//! - [`Arch::DeeplabV3Plus`]: DeepLabv3+-lite ([`deeplab`]).
//! - [`Arch::Edrsnet`]: EDRSNet, context and edge branches and a training-only edge head
//!   ([`edrsnet`]).
//!
//! SegNet and the FCNs share the VGG blocks of [`vgg`]; IRDC-Net and DeepLabv3+ share the
//! MobileNetV2 encoder of [`mobilenet`] (built from [`irdc`]'s inverted residual block).
//!
//! Input: RGB u8 frames, normalised by [`normalize_rgb`]. Output: `[n, 2, h, w]` logits at
//! input resolution (class 1 = the positive class of a [`Mask`](crate::Mask)).

pub mod config;
pub mod deeplab;
pub mod edrsnet;
pub mod fcn;
pub mod irdc;
pub mod irdc_net;
pub mod mobilenet;
pub mod model;
pub mod segnet;
pub mod unpool_segnet;
pub mod vgg;

pub use config::{Arch, ModelConfig};
pub use model::{Model, normalize_rgb, normalize_value};
