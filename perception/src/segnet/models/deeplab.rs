//! DeepLabv3+-lite (Chen et al. 2018; the workpiece segmenter of
//! peg-in-hole-segmentation.txt, Section 4): [`Arch::DeeplabV3Plus`](super::Arch::DeeplabV3Plus).
//!
//! Shapes for a 3x120x160 input and width `w` (16 by default):
//! - backbone: MobileNetV2 ([`MobileNetV2`], channels times `w / 32`) at output stride 16:
//!   the 160-channel stage's stride 2 becomes 1 and the depthwise convolutions after it are
//!   dilated 2 (atrous, DeepLab's rule), so the last features are 10w x 8 x 10 instead of
//!   x 4 x 5. The low-level features are the 24-channel stage's output at stride 4:
//!   3w/4 x 30 x 40.
//! - ASPP on the 10w features, each branch `a = 4w` channels + BN + ReLU: a 1x1
//!   convolution; three 3x3 atrous convolutions at rates 2, 4 and 6; image pooling (global
//!   average, 1x1 convolution, BN, ReLU, broadcast back to 8 x 10). The five are
//!   concatenated (5a) and projected by a 1x1 convolution to `a` + BN + ReLU.
//! - decoder (v3+): the ASPP output upsampled bilinearly to the low-level map (4x: 8 x 10
//!   -> 30 x 40, to its exact size, which also covers odd inputs), concatenated with the
//!   low-level features reduced by a 1x1 convolution to `3a/16` channels (v3+'s 48 for its
//!   256) + BN + ReLU, then two 3x3 convolutions to `a` + BN + ReLU, a 1x1 classifier to 2
//!   (with bias), and bilinear upsampling to the input size (4x).
//!
//! The rates. DeepLabv3 uses 6, 12 and 18 at output stride 16 on a 513 x 513 crop, a
//! 33 x 33 map, where the three 3x3 kernels span 13, 25 and 37 cells: 0.4, 0.75 and 1.1 of
//! the map. Here the map is 8 x 10 (at 160 x 120); at rates 12 and 18 every tap but the
//! centre would fall in the padding (the kernels degenerate to 1x1, the case DeepLabv3's
//! image pooling is there for), while 2, 4 and 6 span 5, 9 and 13 cells, 0.5, 0.9 and
//! 1.3 of the 10-cell width: the same progression (1 : 2 : 3, from a local window to about
//! the whole map), the rates scaled by the map size (6, 12, 18 times 10 / 33 are 1.8, 3.6
//! and 5.5).
//!
//! How it differs from DeepLabv3+ (and the peg-in-hole paper's instance of it):
//! - **Backbone.** A MobileNetV2 (DeepLab's own mobile backbone) at x0.5 instead of the
//!   paper's Xception-65, and no ImageNet (or other) pre-training: trained from scratch,
//!   seeded (ChaCha8).
//! - **Width.** ASPP and decoder have `4w` = 64 channels at w = 16 instead of 256, the
//!   low-level projection 12 instead of 48; the ASPP and decoder 3x3 convolutions are
//!   dense atrous convolutions (DeepLabv3's), not v3+'s depthwise-separable ones.
//! - **Decoder.** Two 3x3 convolutions after the concatenation, as DeepLabv3+ has (the
//!   peg-in-hole paper's description names one).
//! - **Rates** 2/4/6 instead of 6/12/18 (above). No dropout (v3+ has 0.1 after the
//!   projection); balanced cross-entropy, the trainer's loss for every model, not DeepLab's
//!   plain cross-entropy.
//! - Batch norm in the image-pooling branch (as DeepLabv3's) normalises one value per image
//!   and channel, so in training it needs a batch of two or more to carry information; with
//!   a batch of one that branch outputs its shift (beta) and passes no gradient.

use rand_chacha::ChaCha8Rng;

use super::super::layers::{AdaptiveAvgPool, Bilinear, Conv2d, concat_channels, split_channels};
use super::super::param::ParamStore;
use super::super::tensor::Tensor;
use super::mobilenet::MobileNetV2;
use super::vgg::ConvBnRelu;

/// The backbone's output stride.
pub const OUTPUT_STRIDE: usize = 16;
/// The MobileNetV2 stage whose output is the low-level feature map (the 24-channel stage,
/// stride 4).
pub const LOW_LEVEL_STAGE: usize = 1;
/// The ASPP's atrous rates (see the module docs).
pub const ASPP_RATES: [usize; 3] = [2, 4, 6];

/// DeepLabv3+-lite (see the module docs).
#[derive(Clone, Debug)]
pub struct DeepLabV3Plus {
    enc: MobileNetV2,
    /// 1x1 branch, then the three atrous branches.
    branches: Vec<ConvBnRelu>,
    pool: AdaptiveAvgPool,
    pool_proj: ConvBnRelu,
    pool_up: Bilinear,
    project: ConvBnRelu,
    low: ConvBnRelu,
    up_aspp: Bilinear,
    dec1: ConvBnRelu,
    dec2: ConvBnRelu,
    classifier: Conv2d,
    up_out: Bilinear,
    aspp_c: usize,
    low_c: usize,
}

impl DeepLabV3Plus {
    /// Builds the network for base width `width`.
    pub fn new(ps: &mut ParamStore, rng: &mut ChaCha8Rng, width: usize) -> Self {
        let enc = MobileNetV2::new(ps, rng, width, OUTPUT_STRIDE, &[LOW_LEVEL_STAGE]);
        let (cin, a) = (enc.out_channels(), Self::aspp_channels(width));
        let mut branches = vec![ConvBnRelu::new(ps, rng, "aspp.b0", cin, a, 1)];
        for (i, &r) in ASPP_RATES.iter().enumerate() {
            let name = format!("aspp.b{}", i + 1);
            branches.push(ConvBnRelu::new(ps, rng, &name, cin, a, 3).with_dilation(r));
        }
        let pool_proj = ConvBnRelu::new(ps, rng, "aspp.pool", cin, a, 1);
        let project = ConvBnRelu::new(ps, rng, "aspp.project", 5 * a, a, 1);
        let low_c = Self::low_level_channels(width);
        let low_in = enc.stage_channels[LOW_LEVEL_STAGE];
        let low = ConvBnRelu::new(ps, rng, "dec.low", low_in, low_c, 1);
        let dec1 = ConvBnRelu::new(ps, rng, "dec.conv1", a + low_c, a, 3);
        let dec2 = ConvBnRelu::new(ps, rng, "dec.conv2", a, a, 3);
        let classifier = Conv2d::new(ps, rng, "dec.classifier", a, 2, 1, 1, false, true);
        Self {
            enc,
            branches,
            pool: AdaptiveAvgPool::new(1),
            pool_proj,
            pool_up: Bilinear::default(),
            project,
            low,
            up_aspp: Bilinear::default(),
            dec1,
            dec2,
            classifier,
            up_out: Bilinear::default(),
            aspp_c: a,
            low_c,
        }
    }

    /// ASPP and decoder channels: `4 width` (DeepLabv3+'s 256 at `width = 64`).
    pub fn aspp_channels(width: usize) -> usize {
        4 * width
    }

    /// The low-level projection's channels: `3 width / 4`, at least 1 (v3+'s 48 at
    /// `width = 64`).
    pub fn low_level_channels(width: usize) -> usize {
        (3 * width / 4).max(1)
    }

    /// Forward pass: `[n, 3, h, w]` to `[n, 2, h, w]` logits (any `h, w >= 1`).
    pub fn forward(&mut self, ps: &mut ParamStore, x: &Tensor, train: bool) -> Tensor {
        let (f, taps) = self.enc.forward(ps, x, train);
        let mut outs: Vec<Tensor> = self
            .branches
            .iter_mut()
            .map(|b| b.forward(ps, &f, train))
            .collect();
        let g = self.pool.forward(&f);
        let g = self.pool_proj.forward(ps, &g, train);
        self.pool_up = Bilinear::new(1, 1, f.h, f.w);
        outs.push(self.pool_up.forward(&g));
        let cat = concat_channels(&outs.iter().collect::<Vec<_>>());
        let aspp = self.project.forward(ps, &cat, train);
        let low = self.low.forward(ps, &taps[0], train);
        self.up_aspp = Bilinear::new(aspp.h, aspp.w, low.h, low.w);
        let up = self.up_aspp.forward(&aspp);
        let d = self.dec1.forward(ps, &concat_channels(&[&up, &low]), train);
        let d = self.dec2.forward(ps, &d, train);
        let s = self.classifier.forward(ps, &d, train);
        self.up_out = Bilinear::new(s.h, s.w, x.h, x.w);
        self.up_out.forward(&s)
    }

    /// Backward pass from the logits' gradient.
    pub fn backward(&mut self, ps: &mut ParamStore, dlogits: &Tensor) {
        let (a, low_c) = (self.aspp_c, self.low_c);
        let d = self.up_out.backward(dlogits);
        let d = self.classifier.backward(ps, &d);
        let d = self.dec2.backward(ps, &d);
        let d = self.dec1.backward(ps, &d);
        let parts = split_channels(&d, &[a, low_c]);
        let dlow = self.low.backward(ps, &parts[1]);
        let daspp = self.up_aspp.backward(&parts[0]);
        let dcat = self.project.backward(ps, &daspp);
        let parts = split_channels(&dcat, &[a; 5]);
        let dg = self.pool_up.backward(&parts[4]);
        let dg = self.pool_proj.backward(ps, &dg);
        let mut df = self.pool.backward(&dg);
        for (b, p) in self.branches.iter_mut().zip(&parts) {
            df.add_assign(&b.backward(ps, p));
        }
        self.enc.backward(ps, &df, &[dlow]);
    }
}
