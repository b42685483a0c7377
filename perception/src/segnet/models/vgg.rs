//! VGG building blocks shared by [`SegNet`](super::unpool_segnet::UnpoolSegNet) and the
//! [`Fcn`](super::fcn::Fcn)s: a 3x3 convolution (stride 1, padding 1, no bias) + batch
//! norm + ReLU, and a stage of two of them.
//!
//! VGG16 itself has no batch norm; SegNet's encoder is VGG16 with batch norm after every
//! convolution, and the FCNs here use the same blocks, since they are trained from scratch
//! (no ImageNet weights) and batch norm is what makes that quick.

use rand_chacha::ChaCha8Rng;

use super::super::layers::{BatchNorm2d, Conv2d, Relu};
use super::super::param::ParamStore;
use super::super::tensor::Tensor;

/// conv `k x k` (stride 1, padding `k / 2`) `cin -> cout`, BN, ReLU; same spatial size.
#[derive(Clone, Debug)]
pub struct ConvBnRelu {
    /// The convolution.
    pub conv: Conv2d,
    /// Its batch norm.
    pub bn: BatchNorm2d,
    act: Relu,
}

impl ConvBnRelu {
    /// A block named `name` (`name.conv`, `name.bn`).
    pub fn new(
        ps: &mut ParamStore,
        rng: &mut ChaCha8Rng,
        name: &str,
        cin: usize,
        cout: usize,
        k: usize,
    ) -> Self {
        Self {
            conv: Conv2d::new(
                ps,
                rng,
                &format!("{name}.conv"),
                cin,
                cout,
                k,
                1,
                false,
                false,
            ),
            bn: BatchNorm2d::new(ps, &format!("{name}.bn"), cout),
            act: Relu::default(),
        }
    }

    /// The same block with its convolution dilated `d` (atrous; see
    /// [`Conv2d::with_dilation`]).
    pub fn with_dilation(mut self, d: usize) -> Self {
        self.conv = self.conv.with_dilation(d);
        self
    }

    /// Forward pass: `[n, cin, h, w]` to `[n, cout, h, w]`.
    pub fn forward(&mut self, ps: &mut ParamStore, x: &Tensor, train: bool) -> Tensor {
        let h = self.conv.forward(ps, x, train);
        let h = self.bn.forward(ps, &h, train);
        self.act.forward(h, train)
    }

    /// Backward pass; returns the input's gradient (empty when the convolution's
    /// `input_grad` is off).
    pub fn backward(&mut self, ps: &mut ParamStore, dy: &Tensor) -> Tensor {
        let d = self.act.backward(dy.clone());
        let d = self.bn.backward(ps, &d);
        self.conv.backward(ps, &d)
    }
}

/// Two 3x3 [`ConvBnRelu`]s, `cin -> cmid -> cout` (`name.0`, `name.1`).
#[derive(Clone, Debug)]
pub struct Stage {
    /// The two blocks, in order.
    pub blocks: [ConvBnRelu; 2],
}

impl Stage {
    /// A stage named `name`.
    pub fn new(
        ps: &mut ParamStore,
        rng: &mut ChaCha8Rng,
        name: &str,
        cin: usize,
        cmid: usize,
        cout: usize,
    ) -> Self {
        Self {
            blocks: [
                ConvBnRelu::new(ps, rng, &format!("{name}.0"), cin, cmid, 3),
                ConvBnRelu::new(ps, rng, &format!("{name}.1"), cmid, cout, 3),
            ],
        }
    }

    /// Forward pass: `[n, cin, h, w]` to `[n, cout, h, w]`.
    pub fn forward(&mut self, ps: &mut ParamStore, x: &Tensor, train: bool) -> Tensor {
        let h = self.blocks[0].forward(ps, x, train);
        self.blocks[1].forward(ps, &h, train)
    }

    /// Backward pass; returns the input's gradient.
    pub fn backward(&mut self, ps: &mut ParamStore, dy: &Tensor) -> Tensor {
        let d = self.blocks[1].backward(ps, dy);
        self.blocks[0].backward(ps, &d)
    }
}
