//! FCN-32s, FCN-16s and FCN-8s (Long, Shelhamer and Darrell) on a VGG-like encoder,
//! scaled to run on a CPU.
//!
//! Shapes for a 3x120x160 input and width `w` (VGG16 has w = 64):
//! - padding: the input is zero-padded at the bottom and right to the next multiple of 32
//!   (120 x 160 -> 128 x 160), so that all five poolings halve exactly and the skips line
//!   up; the logits are cropped back to the input size at the end. (FCN pads by 100 and
//!   crops each skip and the output by the offsets that padding implies; padding to a
//!   multiple of the output stride and cropping the top-left is the same idea with no
//!   offsets to track. 0 is the normalised mid-grey.)
//! - encoder: five stages of two conv 3x3 + BN + ReLU (VGG16 has 2, 2, 3, 3, 3), widths
//!   w, 2w, 4w, 8w, 8w, each followed by 2x2 max pooling: pool3 4w x 16 x 20 (stride 8),
//!   pool4 8w x 8 x 10 (stride 16), pool5 8w x 4 x 5 (stride 32).
//! - "fc6" conv 3x3 8w -> 16w and "fc7" conv 1x1 16w -> 16w, each + BN + ReLU (VGG's fully
//!   connected layers as convolutions; fc6's 7x7 kernel shrinks to 3x3, since pool5 is only
//!   4 x 5 here; no dropout), then "score_fr" 1x1 16w -> 2 with bias: 2 x 4 x 5.
//! - FCN-32s: score_fr upsampled 32x to 2 x 128 x 160, cropped to 2 x 120 x 160.
//! - FCN-16s: score_fr upsampled 2x and added to "score_pool4" (1x1 8w -> 2 with bias on
//!   pool4): 2 x 8 x 10; upsampled 16x and cropped.
//! - FCN-8s: that sum upsampled 2x and added to "score_pool3" (1x1 4w -> 2 on pool3):
//!   2 x 16 x 20; upsampled 8x and cropped.
//!
//! Every upsampling is fixed bilinear interpolation (`align_corners = false`). FCN's
//! in-network 2x upsamplings are transposed convolutions initialised to bilinear and then
//! learnt, and its final 8x/16x/32x ones are fixed bilinear; with two classes a learnt
//! 2x upsampling is a 2x2-class 4x4 kernel, 64 weights, the IRDC baseline here already
//! upsamples bilinearly, and fixed upsampling keeps the models' inference a plain forward
//! pass. The skip scores start from the same Kaiming initialisation as every other layer
//! rather than FCN's zeros, which FCN uses when it grows FCN-16s out of a trained FCN-32s;
//! here each variant is trained from scratch.

use rand_chacha::ChaCha8Rng;

use super::super::layers::{Bilinear, Conv2d, MaxPool2, crop_top_left, pad_bottom_right};
use super::super::param::ParamStore;
use super::super::tensor::Tensor;
use super::vgg::{ConvBnRelu, Stage};

/// Encoder stages (each ends in a 2x2 pooling).
pub const STAGES: usize = 5;
/// The output stride the input is padded to a multiple of: `2^STAGES`.
pub const OUTPUT_STRIDE: usize = 1 << STAGES;
/// Encoder widths in units of the base width.
pub const STAGE_WIDTHS: [usize; STAGES] = [1, 2, 4, 8, 8];

/// The FCN variant: how many skips (pool4, then pool3) join the stride-32 scores.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Variant {
    /// No skip: output stride 32.
    Fcn32s,
    /// pool4's scores: output stride 16.
    Fcn16s,
    /// pool4's and pool3's scores: output stride 8.
    Fcn8s,
}

impl Variant {
    /// Skips joined: 0, 1 or 2.
    pub fn skips(self) -> usize {
        match self {
            Variant::Fcn32s => 0,
            Variant::Fcn16s => 1,
            Variant::Fcn8s => 2,
        }
    }
}

/// An FCN (see the module docs).
#[derive(Clone, Debug)]
pub struct Fcn {
    /// Which variant.
    pub variant: Variant,
    enc: Vec<Stage>,
    pools: Vec<MaxPool2>,
    fc6: ConvBnRelu,
    fc7: ConvBnRelu,
    score_fr: Conv2d,
    score_pool4: Option<Conv2d>,
    score_pool3: Option<Conv2d>,
    up_pool4: Bilinear,
    up_pool3: Bilinear,
    up_out: Bilinear,
    input_hw: (usize, usize),
    padded_hw: (usize, usize),
}

impl Fcn {
    /// Builds `variant` for base width `width`.
    pub fn new(ps: &mut ParamStore, rng: &mut ChaCha8Rng, width: usize, variant: Variant) -> Self {
        let mut enc = Vec::new();
        let mut cin = 3;
        for (s, &m) in STAGE_WIDTHS.iter().enumerate() {
            let c = m * width;
            enc.push(Stage::new(ps, rng, &format!("enc.s{s}"), cin, c, c));
            cin = c;
        }
        enc[0].blocks[0].conv.input_grad = false;
        let fc = 16 * width;
        let fc6 = ConvBnRelu::new(ps, rng, "fc6", cin, fc, 3);
        let fc7 = ConvBnRelu::new(ps, rng, "fc7", fc, fc, 1);
        let score_fr = Conv2d::new(ps, rng, "head.score_fr", fc, 2, 1, 1, false, true);
        let score = |ps: &mut ParamStore, rng: &mut ChaCha8Rng, name: &str, stage: usize| {
            let c = STAGE_WIDTHS[stage] * width;
            Conv2d::new(ps, rng, name, c, 2, 1, 1, false, true)
        };
        let score_pool4 = (variant.skips() >= 1).then(|| score(ps, rng, "head.score_pool4", 3));
        let score_pool3 = (variant.skips() >= 2).then(|| score(ps, rng, "head.score_pool3", 2));
        Self {
            variant,
            enc,
            pools: vec![MaxPool2::default(); STAGES],
            fc6,
            fc7,
            score_fr,
            score_pool4,
            score_pool3,
            up_pool4: Bilinear::default(),
            up_pool3: Bilinear::default(),
            up_out: Bilinear::default(),
            input_hw: (0, 0),
            padded_hw: (0, 0),
        }
    }

    /// The size an `h x w` input is padded to: the next multiples of [`OUTPUT_STRIDE`].
    pub fn padded_size(h: usize, w: usize) -> (usize, usize) {
        (
            h.div_ceil(OUTPUT_STRIDE) * OUTPUT_STRIDE,
            w.div_ceil(OUTPUT_STRIDE) * OUTPUT_STRIDE,
        )
    }

    /// Forward pass: `[n, 3, h, w]` to `[n, 2, h, w]` logits (any `h, w >= 1`).
    pub fn forward(&mut self, ps: &mut ParamStore, x: &Tensor, train: bool) -> Tensor {
        let (ph, pw) = Self::padded_size(x.h, x.w);
        self.input_hw = (x.h, x.w);
        self.padded_hw = (ph, pw);
        let mut f = pad_bottom_right(x, ph, pw);
        let (mut pool3, mut pool4) = (Tensor::default(), Tensor::default());
        for (s, (stage, pool)) in self.enc.iter_mut().zip(&mut self.pools).enumerate() {
            f = stage.forward(ps, &f, train);
            f = pool.forward(&f, train);
            match s {
                2 if self.score_pool3.is_some() => pool3 = f.clone(),
                3 if self.score_pool4.is_some() => pool4 = f.clone(),
                _ => {}
            }
        }
        f = self.fc6.forward(ps, &f, train);
        f = self.fc7.forward(ps, &f, train);
        let mut s = self.score_fr.forward(ps, &f, train);
        if let Some(score) = &mut self.score_pool4 {
            self.up_pool4 = Bilinear::new(s.h, s.w, pool4.h, pool4.w);
            let mut up = self.up_pool4.forward(&s);
            up.add_assign(&score.forward(ps, &pool4, train));
            s = up;
        }
        if let Some(score) = &mut self.score_pool3 {
            self.up_pool3 = Bilinear::new(s.h, s.w, pool3.h, pool3.w);
            let mut up = self.up_pool3.forward(&s);
            up.add_assign(&score.forward(ps, &pool3, train));
            s = up;
        }
        self.up_out = Bilinear::new(s.h, s.w, ph, pw);
        crop_top_left(&self.up_out.forward(&s), x.h, x.w)
    }

    /// Backward pass from the logits' gradient.
    pub fn backward(&mut self, ps: &mut ParamStore, dlogits: &Tensor) {
        let (ph, pw) = self.padded_hw;
        let mut d = self.up_out.backward(&pad_bottom_right(dlogits, ph, pw));
        let mut dpool3 = None;
        if let Some(score) = &mut self.score_pool3 {
            dpool3 = Some(score.backward(ps, &d));
            d = self.up_pool3.backward(&d);
        }
        let mut dpool4 = None;
        if let Some(score) = &mut self.score_pool4 {
            dpool4 = Some(score.backward(ps, &d));
            d = self.up_pool4.backward(&d);
        }
        d = self.score_fr.backward(ps, &d);
        d = self.fc7.backward(ps, &d);
        d = self.fc6.backward(ps, &d);
        for (s, (stage, pool)) in self.enc.iter_mut().zip(&mut self.pools).enumerate().rev() {
            match (s, &dpool3, &dpool4) {
                (2, Some(g), _) | (3, _, Some(g)) => d.add_assign(g),
                _ => {}
            }
            d = pool.backward(&d);
            d = stage.backward(ps, &d);
        }
    }
}
