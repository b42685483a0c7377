//! IRDC-Net as published (irdc-net-mobile-robot.txt, Section 3.1, "FCN-MobileNetV2"), as
//! closely as this engine allows: [`Arch::IrdcNet`](super::Arch::IrdcNet).
//!
//! Shapes for a 3x120x160 input and width `w` (MobileNetV2 x0.5 is w = 16, x1.0 w = 32):
//! - padding: the input is zero-padded at the bottom and right to the next multiple of 32
//!   (120 x 160 -> 128 x 160; 0 is the normalised mid-grey), so every stride-2 layer
//!   halves exactly and the learnt upsamplings line up with the skip; the logits are
//!   cropped back to the input size (the FCNs here do the same).
//! - encoder: MobileNetV2 ([`MobileNetV2`], its Table 2: `(t, c, n, s)` = (1, 16, 1, 1),
//!   (6, 24, 2, 2), (6, 32, 3, 2), (6, 64, 4, 2), (6, 96, 3, 1), (6, 160, 3, 2),
//!   (6, 320, 1, 1) after a 3x3 / 2 stem to 32, channels times `w / 32`), 17 inverted
//!   residual blocks (1x1 expand + ReLU6, 3x3 depthwise + ReLU6, linear 1x1 projection,
//!   the paper's Figure 2), output stride 32: 10w x 4 x 5.
//! - MobileNetV2's last layer, the paper's "conv2d layer 1280 ... 7 x 7" (the 1280
//!   features its classifier reads, 7 x 7 at 224 x 224): 1x1 conv 10w -> 1280 + BN + ReLU6
//!   (MobileNetV2 keeps these 1280 for width multipliers below 1 and scales them above:
//!   `max(1280, 40 w)`).
//! - FCN decoder with multi-scale fusion: "conv2d(1280, num_classes, kernel_size = 1)"
//!   (with bias) gives 2 x 4 x 5 scores at stride 32; the first "ConvTranspose2d(num_class,
//!   num_class)" upsamples them 2x (kernel 4, stride 2, padding 1) to 2 x 8 x 10, where
//!   they are added to 1x1 scores (with bias) of the last stride-16 features (the 96-channel
//!   stage, 3w x 8 x 10: FCN-16s's pool4 skip); the second ConvTranspose2d upsamples the
//!   sum 16x (kernel 32, stride 16, padding 8) to 2 x 128 x 160, "equal to input size",
//!   cropped to 2 x 120 x 160. Both transposed convolutions are learnt, initialised to
//!   bilinear interpolation ([`ConvTranspose2d::bilinear`], FCN's initialisation), with no
//!   bias (FCN's; the scores before them have one).
//! - loss: the paper's balanced cross-entropy (Eq. 1), which the trainer already uses for
//!   every model ([`balanced_cross_entropy`](crate::segnet::loss::balanced_cross_entropy)).
//!
//! How it differs from the paper:
//! - **No ImageNet pre-training.** The paper starts from a trained MobileNetV2 ("leveraging
//!   a trained model from antecedent networks"); this one is trained from scratch, seeded
//!   (ChaCha8), with batch norm after every convolution as MobileNetV2 has.
//! - **Width scaled.** The paper runs MobileNetV2 x1.0 (w = 32, about 3.3 M parameters by
//!   its count); the default here is w = 16, x0.5, with channels rounded to the nearest
//!   integer rather than MobileNetV2's multiple of 8 (so 24 x 0.5 stays 12).
//! - **17 blocks.** The paper says "15 inverted residual (IR) blocks"; MobileNetV2's table,
//!   which it cites and whose 1280-channel stride-32 output its decoder reads, has 17, and
//!   those are what is built (which 2 the count leaves out it does not say).
//! - **One skip.** The paper lists two transposed convolutions and speaks of multi-scale
//!   fusion without naming the skip; one skip between two upsamplings is FCN-16s's layout,
//!   so the stride-16 features are the ones fused. The decoder's layer list has no
//!   activations or normalisation, and none is added.
//! - **Input size.** 160 x 120 (padded to 160 x 128) instead of 224 x 224, so the stride-32
//!   map is 4 x 5 instead of 7 x 7. No FP16 quantisation (Section 3.3): f32 throughout.
//!
//! How it differs from [`Arch::Irdc`](super::Arch::Irdc), the older IRDC-Net-like
//! baseline (kept unchanged: its weights are shipped): that one has five stages of
//! expansion 4 (w, 3w/2, 2w, 4w, 6w, 8 blocks, output stride 16), no 1280-channel layer,
//! a skip at stride 8 and fixed bilinear upsampling; this one has MobileNetV2's 17 blocks
//! of expansion 6 to output stride 32, the 1280 features, the skip at stride 16 and learnt
//! transposed-convolution upsampling.

use rand_chacha::ChaCha8Rng;

use super::super::layers::{
    BatchNorm2d, Conv2d, ConvTranspose2d, Relu6, crop_top_left, pad_bottom_right,
};
use super::super::param::ParamStore;
use super::super::tensor::Tensor;
use super::mobilenet::MobileNetV2;

/// The output stride the input is padded to a multiple of.
pub const OUTPUT_STRIDE: usize = 32;
/// The MobileNetV2 stage whose output is the skip: the 96-channel one, the last at stride
/// 16.
pub const SKIP_STAGE: usize = 4;
/// MobileNetV2's last feature width at x1.0 and below.
pub const LAST_CHANNELS: usize = 1280;

/// IRDC-Net as published (see the module docs).
#[derive(Clone, Debug)]
pub struct IrdcNetPaper {
    enc: MobileNetV2,
    last: Conv2d,
    last_bn: BatchNorm2d,
    last_act: Relu6,
    score32: Conv2d,
    score16: Conv2d,
    up2: ConvTranspose2d,
    up16: ConvTranspose2d,
    padded_hw: (usize, usize),
}

impl IrdcNetPaper {
    /// Builds the network for base width `width`.
    pub fn new(ps: &mut ParamStore, rng: &mut ChaCha8Rng, width: usize) -> Self {
        let enc = MobileNetV2::new(ps, rng, width, OUTPUT_STRIDE, &[SKIP_STAGE]);
        let last_c = Self::last_channels(width);
        let last = Conv2d::new(
            ps,
            rng,
            "enc.last.conv",
            enc.out_channels(),
            last_c,
            1,
            1,
            false,
            false,
        );
        let last_bn = BatchNorm2d::new(ps, "enc.last.bn", last_c);
        let score32 = Conv2d::new(ps, rng, "head.score32", last_c, 2, 1, 1, false, true);
        let skip_c = enc.stage_channels[SKIP_STAGE];
        let score16 = Conv2d::new(ps, rng, "head.score16", skip_c, 2, 1, 1, false, true);
        Self {
            enc,
            last,
            last_bn,
            last_act: Relu6::default(),
            score32,
            score16,
            up2: ConvTranspose2d::bilinear(ps, "head.up2", 2, 2),
            up16: ConvTranspose2d::bilinear(ps, "head.up16", 2, 16),
            padded_hw: (0, 0),
        }
    }

    /// The width of MobileNetV2's last 1x1 layer: `max(1280, 40 width)`.
    pub fn last_channels(width: usize) -> usize {
        LAST_CHANNELS.max(40 * width)
    }

    /// The size an `h x w` input is padded to: the next multiples of [`OUTPUT_STRIDE`].
    pub fn padded_size(h: usize, w: usize) -> (usize, usize) {
        (
            h.max(1).div_ceil(OUTPUT_STRIDE) * OUTPUT_STRIDE,
            w.max(1).div_ceil(OUTPUT_STRIDE) * OUTPUT_STRIDE,
        )
    }

    /// Forward pass: `[n, 3, h, w]` to `[n, 2, h, w]` logits (any `h, w >= 1`).
    pub fn forward(&mut self, ps: &mut ParamStore, x: &Tensor, train: bool) -> Tensor {
        let (ph, pw) = Self::padded_size(x.h, x.w);
        self.padded_hw = (ph, pw);
        let (f, taps) = self.enc.forward(ps, &pad_bottom_right(x, ph, pw), train);
        let f = self.last.forward(ps, &f, train);
        let f = self.last_bn.forward(ps, &f, train);
        let f = self.last_act.forward(f, train);
        let s = self.score32.forward(ps, &f, train);
        let mut s = self.up2.forward(ps, &s, train);
        s.add_assign(&self.score16.forward(ps, &taps[0], train));
        let out = self.up16.forward(ps, &s, train);
        crop_top_left(&out, x.h, x.w)
    }

    /// Backward pass from the logits' gradient.
    pub fn backward(&mut self, ps: &mut ParamStore, dlogits: &Tensor) {
        let (ph, pw) = self.padded_hw;
        let ds = self.up16.backward(ps, &pad_bottom_right(dlogits, ph, pw));
        let dskip = self.score16.backward(ps, &ds);
        let d = self.up2.backward(ps, &ds);
        let d = self.score32.backward(ps, &d);
        let d = self.last_act.backward(d);
        let d = self.last_bn.backward(ps, &d);
        let d = self.last.backward(ps, &d);
        self.enc.backward(ps, &d, &[dskip]);
    }
}
