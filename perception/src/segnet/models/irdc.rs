//! An IRDC-Net-like real-valued baseline (irdc-net-mobile-robot.txt, Section 3.1): a
//! MobileNetV2 inverted-residual encoder and an FCN decoder with multi-scale fusion.
//!
//! Shapes for a 3x120x160 input and width `w` (MobileNetV2 x0.5 has w = 16):
//! - stem: conv 3x3 / 2, 3 -> w, BN, ReLU6 (60 x 80).
//! - inverted residuals `(expansion t, channels, repeats, stride)`: (1, w, 1, 1),
//!   (4, 3w/2, 2, 2), (4, 2w, 2, 2) (output stride 8: the skip), (4, 4w, 2, 2),
//!   (4, 6w, 1, 1) (output stride 16). Each is 1x1 expand + BN + ReLU6 (when t > 1), 3x3
//!   depthwise + BN + ReLU6, 1x1 project + BN (linear), plus the input when stride 1 and
//!   the channels agree.
//! - FCN head: 1x1 class scores at stride 16, upsampled bilinearly to stride 8 and added to
//!   1x1 scores of the skip features, then upsampled to the input size. The paper's
//!   transposed convolutions are replaced by fixed bilinear upsampling (FCN initialises
//!   them to bilinear; learning them adds little for two classes).

use rand_chacha::ChaCha8Rng;

use super::super::layers::{BatchNorm2d, Bilinear, Conv2d, DepthwiseConv2d, Relu6};
use super::super::param::ParamStore;
use super::super::tensor::Tensor;

/// One MobileNetV2 inverted-residual block (also the blocks of
/// [`MobileNetV2`](super::mobilenet::MobileNetV2)).
#[derive(Clone, Debug)]
pub struct InvertedResidual {
    expand: Option<(Conv2d, BatchNorm2d, Relu6)>,
    dw: DepthwiseConv2d,
    dw_bn: BatchNorm2d,
    dw_act: Relu6,
    project: Conv2d,
    project_bn: BatchNorm2d,
    residual: bool,
}

impl InvertedResidual {
    /// Block `name` from `cin` to `cout` channels, expansion `t`, depthwise stride
    /// `stride`.
    pub(crate) fn new(
        ps: &mut ParamStore,
        rng: &mut ChaCha8Rng,
        name: &str,
        cin: usize,
        cout: usize,
        t: usize,
        stride: usize,
    ) -> Self {
        let hidden = cin * t;
        let expand = (t != 1).then(|| {
            (
                Conv2d::new(
                    ps,
                    rng,
                    &format!("{name}.expand"),
                    cin,
                    hidden,
                    1,
                    1,
                    false,
                    false,
                ),
                BatchNorm2d::new(ps, &format!("{name}.expand_bn"), hidden),
                Relu6::default(),
            )
        });
        Self {
            expand,
            dw: DepthwiseConv2d::new(ps, rng, &format!("{name}.dw"), hidden, stride),
            dw_bn: BatchNorm2d::new(ps, &format!("{name}.dw_bn"), hidden),
            dw_act: Relu6::default(),
            project: Conv2d::new(
                ps,
                rng,
                &format!("{name}.project"),
                hidden,
                cout,
                1,
                1,
                false,
                false,
            ),
            project_bn: BatchNorm2d::new(ps, &format!("{name}.project_bn"), cout),
            residual: stride == 1 && cin == cout,
        }
    }

    /// The same block with its depthwise convolution dilated by `d` (atrous).
    pub(crate) fn with_dilation(mut self, d: usize) -> Self {
        self.dw = self.dw.with_dilation(d);
        self
    }

    /// Forward pass.
    pub(crate) fn forward(&mut self, ps: &mut ParamStore, x: &Tensor, train: bool) -> Tensor {
        let mut h = match &mut self.expand {
            Some((conv, bn, act)) => {
                let h = conv.forward(ps, x, train);
                let h = bn.forward(ps, &h, train);
                act.forward(h, train)
            }
            None => x.clone(),
        };
        h = self.dw.forward(ps, &h, train);
        h = self.dw_bn.forward(ps, &h, train);
        h = self.dw_act.forward(h, train);
        h = self.project.forward(ps, &h, train);
        let mut y = self.project_bn.forward(ps, &h, train);
        if self.residual {
            y.add_assign(x);
        }
        y
    }

    /// Backward pass; returns the input's gradient.
    pub(crate) fn backward(&mut self, ps: &mut ParamStore, dy: &Tensor) -> Tensor {
        let d = self.project_bn.backward(ps, dy);
        let d = self.project.backward(ps, &d);
        let d = self.dw_act.backward(d);
        let d = self.dw_bn.backward(ps, &d);
        let mut d = self.dw.backward(ps, &d);
        if let Some((conv, bn, act)) = &mut self.expand {
            d = act.backward(d);
            d = bn.backward(ps, &d);
            d = conv.backward(ps, &d);
        }
        if self.residual {
            d.add_assign(dy);
        }
        d
    }
}

/// The IRDC-Net-like baseline (see the module docs).
#[derive(Clone, Debug)]
pub struct IrdcNet {
    stem: Conv2d,
    stem_bn: BatchNorm2d,
    stem_act: Relu6,
    blocks: Vec<InvertedResidual>,
    skip_after: usize,
    score_skip: Conv2d,
    score_deep: Conv2d,
    up_deep: Bilinear,
    up_out: Bilinear,
}

impl IrdcNet {
    /// Builds the network for base width `width`.
    pub fn new(ps: &mut ParamStore, rng: &mut ChaCha8Rng, width: usize) -> Self {
        let w = width;
        let mut stem = Conv2d::new(ps, rng, "stem.conv", 3, w, 3, 2, false, false);
        stem.input_grad = false;
        let stem_bn = BatchNorm2d::new(ps, "stem.bn", w);
        let plan = [
            (1, w, 1, 1),
            (4, (3 * w / 2).max(1), 2, 2),
            (4, 2 * w, 2, 2),
            (4, 4 * w, 2, 2),
            (4, 6 * w, 1, 1),
        ];
        let mut blocks = Vec::new();
        let mut cin = w;
        let mut skip_after = 0;
        let mut skip_c = w;
        for (i, &(t, c, n, s)) in plan.iter().enumerate() {
            for r in 0..n {
                let stride = if r == 0 { s } else { 1 };
                let name = format!("enc.ir{i}.{r}");
                blocks.push(InvertedResidual::new(ps, rng, &name, cin, c, t, stride));
                cin = c;
            }
            if i == 2 {
                skip_after = blocks.len() - 1;
                skip_c = c;
            }
        }
        Self {
            stem,
            stem_bn,
            stem_act: Relu6::default(),
            blocks,
            skip_after,
            score_skip: Conv2d::new(ps, rng, "head.score8", skip_c, 2, 1, 1, false, true),
            score_deep: Conv2d::new(ps, rng, "head.score16", cin, 2, 1, 1, false, true),
            up_deep: Bilinear::default(),
            up_out: Bilinear::default(),
        }
    }

    /// Forward pass: `[n, 3, h, w]` to `[n, 2, h, w]` logits.
    pub fn forward(&mut self, ps: &mut ParamStore, x: &Tensor, train: bool) -> Tensor {
        let f = self.stem.forward(ps, x, train);
        let f = self.stem_bn.forward(ps, &f, train);
        let mut f = self.stem_act.forward(f, train);
        let mut skip = Tensor::default();
        for (i, b) in self.blocks.iter_mut().enumerate() {
            f = b.forward(ps, &f, train);
            if i == self.skip_after {
                skip = f.clone();
            }
        }
        let deep = self.score_deep.forward(ps, &f, train);
        self.up_deep = Bilinear::new(deep.h, deep.w, skip.h, skip.w);
        let mut s = self.up_deep.forward(&deep);
        s.add_assign(&self.score_skip.forward(ps, &skip, train));
        self.up_out = Bilinear::new(s.h, s.w, x.h, x.w);
        self.up_out.forward(&s)
    }

    /// Backward pass from the logits' gradient.
    pub fn backward(&mut self, ps: &mut ParamStore, dlogits: &Tensor) {
        let ds = self.up_out.backward(dlogits);
        let dskip = self.score_skip.backward(ps, &ds);
        let ddeep = self.up_deep.backward(&ds);
        let mut d = self.score_deep.backward(ps, &ddeep);
        for (i, b) in self.blocks.iter_mut().enumerate().rev() {
            if i == self.skip_after {
                d.add_assign(&dskip);
            }
            d = b.backward(ps, &d);
        }
        let d = self.stem_act.backward(d);
        let d = self.stem_bn.backward(ps, &d);
        self.stem.backward(ps, &d);
    }
}
