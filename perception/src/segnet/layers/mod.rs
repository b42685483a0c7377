//! The layers a segmentation network is built from, each a forward and a backward pass
//! over NCHW [`Tensor`](super::Tensor)s with parameters in a
//! [`ParamStore`](super::ParamStore). Every backward is checked against finite differences
//! in `tests/segnet_gradients.rs`.

pub mod act;
pub mod conv;
pub mod depthwise;
pub mod norm;
pub mod resample;
pub mod transposed;

pub use act::{Relu, Relu6, SignSte, Tanh, tanh_fast};
pub use conv::{Conv2d, ConvGeom};
pub use depthwise::DepthwiseConv2d;
pub use norm::BatchNorm2d;
pub use resample::{
    AdaptiveAvgPool, Bilinear, MaxPool2, MaxUnpool2, concat_channels, crop_top_left,
    pad_bottom_right, split_channels,
};
pub use transposed::ConvTranspose2d;
