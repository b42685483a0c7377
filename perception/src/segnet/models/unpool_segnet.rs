//! SegNet (Badrinarayanan, Kendall and Cipolla): a VGG encoder whose max-pooling indices
//! drive the decoder's upsampling (max-unpooling), scaled to run on a CPU.
//!
//! Shapes for a 3x120x160 input and width `w` (SegNet's VGG16 has w = 64 and five stages;
//! here four stages of two convolutions each):
//! - encoder stage `s` (`s = 0..4`, widths w, 2w, 4w, 8w): two conv 3x3 + BN + ReLU, then
//!   2x2 max pooling that keeps its argmax indices: w x 60 x 80, 2w x 30 x 40,
//!   4w x 15 x 20, 8w x 7 x 10 (floor; the 15th row is dropped and unpooled to zero).
//! - decoder stage `s` (`s = 3..=0`): max-unpooling with encoder stage `s`'s indices back
//!   to its pre-pooling size, then conv 3x3 + BN + ReLU keeping the width and conv 3x3 +
//!   BN + ReLU down to the next stage's width (w for the last): 4w x 15 x 20, 2w x 30 x 40,
//!   w x 60 x 80, w x 120 x 160.
//! - head: 1x1 conv w -> 2 with bias: 2 x 120 x 160 logits (SegNet's classifier, without
//!   its softmax).
//!
//! Any input size works: pooling floors odd sizes and unpooling restores them, so the
//! logits are always at input resolution.

use rand_chacha::ChaCha8Rng;

use super::super::layers::{Conv2d, MaxPool2, MaxUnpool2};
use super::super::param::ParamStore;
use super::super::tensor::Tensor;
use super::vgg::Stage;

/// Encoder (and decoder) stages.
pub const STAGES: usize = 4;

/// Channels of encoder stage `s` for base width `w`: `w 2^s`.
pub fn stage_width(w: usize, s: usize) -> usize {
    w << s
}

/// SegNet (see the module docs).
#[derive(Clone, Debug)]
pub struct UnpoolSegNet {
    enc: Vec<Stage>,
    pools: Vec<MaxPool2>,
    unpools: Vec<MaxUnpool2>,
    /// Decoder stages, deepest first.
    dec: Vec<Stage>,
    head: Conv2d,
}

impl UnpoolSegNet {
    /// Builds the network for base width `width`.
    pub fn new(ps: &mut ParamStore, rng: &mut ChaCha8Rng, width: usize) -> Self {
        let mut enc = Vec::new();
        let mut cin = 3;
        for s in 0..STAGES {
            let c = stage_width(width, s);
            enc.push(Stage::new(ps, rng, &format!("enc.s{s}"), cin, c, c));
            cin = c;
        }
        enc[0].blocks[0].conv.input_grad = false;
        let dec = (0..STAGES)
            .rev()
            .map(|s| {
                let c = stage_width(width, s);
                let out = if s == 0 {
                    width
                } else {
                    stage_width(width, s - 1)
                };
                Stage::new(ps, rng, &format!("dec.s{s}"), c, c, out)
            })
            .collect();
        Self {
            enc,
            pools: vec![MaxPool2::default(); STAGES],
            unpools: vec![MaxUnpool2::default(); STAGES],
            dec,
            head: Conv2d::new(ps, rng, "head.score", width, 2, 1, 1, false, true),
        }
    }

    /// Forward pass: `[n, 3, h, w]` to `[n, 2, h, w]` logits (`h, w >= 16`, so that the
    /// deepest pooling has something to pool).
    pub fn forward(&mut self, ps: &mut ParamStore, x: &Tensor, train: bool) -> Tensor {
        let mut f = x.clone();
        for (stage, pool) in self.enc.iter_mut().zip(&mut self.pools) {
            f = stage.forward(ps, &f, train);
            f = pool.forward(&f, train);
        }
        for (i, stage) in self.dec.iter_mut().enumerate() {
            let s = STAGES - 1 - i;
            f = self.unpools[s].forward(&f, &self.pools[s]);
            f = stage.forward(ps, &f, train);
        }
        self.head.forward(ps, &f, train)
    }

    /// Backward pass from the logits' gradient.
    pub fn backward(&mut self, ps: &mut ParamStore, dlogits: &Tensor) {
        let mut d = self.head.backward(ps, dlogits);
        for (i, stage) in self.dec.iter_mut().enumerate().rev() {
            let s = STAGES - 1 - i;
            d = stage.backward(ps, &d);
            d = self.unpools[s].backward(&d);
        }
        for (stage, pool) in self.enc.iter_mut().zip(&mut self.pools).rev() {
            d = pool.backward(&d);
            d = stage.backward(ps, &d);
        }
    }
}
