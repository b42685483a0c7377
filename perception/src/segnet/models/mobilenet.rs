//! The MobileNetV2 feature extractor (Sandler et al., Table 2) shared by
//! [`IrdcNetPaper`](super::irdc_net::IrdcNetPaper) and
//! [`DeepLabV3Plus`](super::deeplab::DeepLabV3Plus): a 3x3 / 2 stem convolution and the
//! 17 inverted residual blocks of [`BLOCKS`], with every channel count scaled by the base
//! width (`width / 32`: MobileNetV2 x1.0 is `width = 32`, x0.5 is 16).
//!
//! Each block is 1x1 expand (`t` times) with BN and ReLU6 (absent when `t = 1`), 3x3
//! depthwise with BN and ReLU6, 1x1 linear projection with BN, plus the block's input when
//! the stride is 1 and the channels agree ([`InvertedResidual`], the block of the older IRDC-like
//! baseline, which uses it with other expansions and channels).
//!
//! Output stride: at 32 the blocks run MobileNetV2's strides. At 16 (DeepLab) the one
//! stride that would take the features to stride 32 (the first block of the 160-channel
//! stage) becomes 1, and from the next block on every depthwise convolution is dilated 2,
//! so each keeps the field of view it had at stride 32. This is the rule of DeepLab's own
//! MobileNetV2 (the reference `mobilenet.py` with `output_stride`: the layer whose stride
//! is removed keeps rate 1, the layers after it multiply their rate by that stride).

use rand_chacha::ChaCha8Rng;

use super::super::layers::{BatchNorm2d, Conv2d, Relu6};
use super::super::param::ParamStore;
use super::super::tensor::Tensor;
use super::irdc::InvertedResidual;

/// MobileNetV2's block table: `(expansion t, channels c at x1.0, repeats n, stride s)`
/// per stage (the stride is the first repeat's). The stem before it is a 3x3 / 2
/// convolution to 32 channels, so the stages end at strides 2, 4, 8, 16, 16, 32, 32.
pub const BLOCKS: [(usize, usize, usize, usize); 7] = [
    (1, 16, 1, 1),
    (6, 24, 2, 2),
    (6, 32, 3, 2),
    (6, 64, 4, 2),
    (6, 96, 3, 1),
    (6, 160, 3, 2),
    (6, 320, 1, 1),
];

/// The stem's channels at x1.0.
pub const STEM: usize = 32;

/// `c` MobileNetV2 channels at base width `width` (x1.0 at 32): `round(c width / 32)`, at
/// least 1. (MobileNetV2 also rounds to a multiple of 8, for accelerators; here 24 at x0.5
/// stays 12.)
pub fn scaled(c: usize, width: usize) -> usize {
    ((c * width + 16) / 32).max(1)
}

/// The stem and inverted residual blocks (see the module docs).
#[derive(Clone, Debug)]
pub struct MobileNetV2 {
    stem: Conv2d,
    stem_bn: BatchNorm2d,
    stem_act: Relu6,
    blocks: Vec<InvertedResidual>,
    /// Index of the last block of each stage.
    stage_end: Vec<usize>,
    /// The stages whose outputs [`MobileNetV2::forward`] returns besides the last.
    taps: Vec<usize>,
    /// Output channels of each stage.
    pub stage_channels: Vec<usize>,
    /// Depthwise stride and dilation of each block, in order.
    pub block_geometry: Vec<(usize, usize)>,
}

impl MobileNetV2 {
    /// The extractor at base width `width` and output stride 32 or 16 (any other value is
    /// taken as 32), returning the outputs of `taps` (stage indices into [`BLOCKS`],
    /// ascending) along with the last. Parameters are named `enc.stem.*` and
    /// `enc.ir{stage}.{repeat}.*`.
    pub fn new(
        ps: &mut ParamStore,
        rng: &mut ChaCha8Rng,
        width: usize,
        output_stride: usize,
        taps: &[usize],
    ) -> Self {
        let stem_c = scaled(STEM, width);
        let mut stem = Conv2d::new(ps, rng, "enc.stem.conv", 3, stem_c, 3, 2, false, false);
        stem.input_grad = false;
        let stem_bn = BatchNorm2d::new(ps, "enc.stem.bn", stem_c);
        let (mut current, mut rate) = (2, 1);
        let mut blocks = Vec::new();
        let mut stage_end = Vec::new();
        let mut stage_channels = Vec::new();
        let mut block_geometry = Vec::new();
        let mut cin = stem_c;
        for (i, &(t, c, n, s)) in BLOCKS.iter().enumerate() {
            let c = scaled(c, width);
            for r in 0..n {
                let stride = if r == 0 { s } else { 1 };
                let (stride, dilation) = if output_stride == 16 && current == 16 {
                    let d = rate;
                    rate *= stride;
                    (1, d)
                } else {
                    current *= stride;
                    (stride, 1)
                };
                let name = format!("enc.ir{i}.{r}");
                let block = InvertedResidual::new(ps, rng, &name, cin, c, t, stride);
                blocks.push(block.with_dilation(dilation));
                block_geometry.push((stride, dilation));
                cin = c;
            }
            stage_end.push(blocks.len() - 1);
            stage_channels.push(c);
        }
        let taps = taps
            .iter()
            .copied()
            .filter(|&t| t + 1 < BLOCKS.len())
            .collect();
        Self {
            stem,
            stem_bn,
            stem_act: Relu6::default(),
            blocks,
            stage_end,
            taps,
            stage_channels,
            block_geometry,
        }
    }

    /// Channels of the last stage's output.
    pub fn out_channels(&self) -> usize {
        self.stage_channels[BLOCKS.len() - 1]
    }

    /// Forward pass: the last stage's output and the outputs of the taps, in order.
    pub fn forward(
        &mut self,
        ps: &mut ParamStore,
        x: &Tensor,
        train: bool,
    ) -> (Tensor, Vec<Tensor>) {
        let f = self.stem.forward(ps, x, train);
        let f = self.stem_bn.forward(ps, &f, train);
        let mut f = self.stem_act.forward(f, train);
        let mut kept = Vec::with_capacity(self.taps.len());
        let mut next = 0;
        for (i, b) in self.blocks.iter_mut().enumerate() {
            f = b.forward(ps, &f, train);
            if next < self.taps.len() && i == self.stage_end[self.taps[next]] {
                kept.push(f.clone());
                next += 1;
            }
        }
        (f, kept)
    }

    /// Backward pass from the last output's gradient `dy` and the taps' gradients (in the
    /// order [`MobileNetV2::forward`] returned them).
    pub fn backward(&mut self, ps: &mut ParamStore, dy: &Tensor, dtaps: &[Tensor]) {
        let mut d = dy.clone();
        let mut next = self.taps.len().min(dtaps.len());
        for (i, b) in self.blocks.iter_mut().enumerate().rev() {
            if next > 0 && i == self.stage_end[self.taps[next - 1]] {
                d.add_assign(&dtaps[next - 1]);
                next -= 1;
            }
            d = b.backward(ps, &d);
        }
        let d = self.stem_act.backward(d);
        let d = self.stem_bn.backward(ps, &d);
        self.stem.backward(ps, &d);
    }
}
