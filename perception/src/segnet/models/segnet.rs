//! Binary-SegNet (binary-segnet-mobile-robot.txt, Section 3, Figure 1) and its real-valued
//! twin: a ResNet18-topology encoder and a PSP pyramid-pooling decoder.
//!
//! Shapes for a 3x120x160 input and width `w` (ResNet18 has w = 64; w = 16 fits a CPU):
//! - stem (real-valued): conv 3x3 / 2, 3 -> w, BN, tanh, 2x2 max pool: w x 30 x 40.
//! - four stages of two basic blocks, widths w, 2w, 4w, 8w and strides 1, 2, 2, 1 (the last
//!   stage keeps its resolution, as PSPNet's dilated ResNet keeps output stride 8-16):
//!   8w x 8 x 10 (output stride 16).
//! - PSP decoder: adaptive average pooling to 1x1, 2x2, 3x3, 6x6; each bin a 1x1 conv 8w ->
//!   2w, BN, tanh, bilinear upsampling back; concat with the features (16w channels); 3x3
//!   conv 16w -> 4w, BN, tanh.
//! - head (real-valued): 1x1 conv 4w -> 2 with bias, bilinear upsampling to the input
//!   size: 2 x 120 x 160 logits.
//!
//! A basic block computes `h = tanh(BN(conv1(x)))`, `y = BN(conv2(h)) + shortcut(x)`, the
//! shortcut being identity or a 1x1 / 2 conv + BN when the shape changes. tanh replaces
//! ReLU (Eq. 1); the residual stream is left linear (as in Bi-Real-Net), so that in a
//! binary block every tanh is followed directly by a sign and folds away at inference
//! (sign(tanh(z)) = sign(z)). In `binary_segnet` the decoder's convolutions are binary
//! (Eq. 4), and with `binary_encoder` the blocks' convolutions too; stem and head stay
//! real-valued, as the paper keeps the first and last layers real.

use rand_chacha::ChaCha8Rng;

use super::super::layers::{
    AdaptiveAvgPool, BatchNorm2d, Bilinear, Conv2d, MaxPool2, Tanh, concat_channels, split_channels,
};
use super::super::param::ParamStore;
use super::super::tensor::Tensor;

/// PSP pyramid bins (Binary-SegNet Section 3: 1x1, 2x2, 3x3, 6x6).
pub const PSP_BINS: [usize; 4] = [1, 2, 3, 6];
/// Stage strides of the encoder.
pub const STAGE_STRIDES: [usize; 4] = [1, 2, 2, 1];
/// Basic blocks per stage (ResNet18).
pub const BLOCKS_PER_STAGE: usize = 2;

/// A ResNet basic block with tanh (see the module docs).
#[derive(Clone, Debug)]
pub struct BasicBlock {
    /// First 3x3 convolution (carries the stride).
    pub conv1: Conv2d,
    /// Its batch norm.
    pub bn1: BatchNorm2d,
    act1: Tanh,
    /// Second 3x3 convolution.
    pub conv2: Conv2d,
    /// Its batch norm.
    pub bn2: BatchNorm2d,
    /// 1x1 projection shortcut when the shape changes.
    pub down: Option<(Conv2d, BatchNorm2d)>,
}

impl BasicBlock {
    fn new(
        ps: &mut ParamStore,
        rng: &mut ChaCha8Rng,
        name: &str,
        cin: usize,
        cout: usize,
        stride: usize,
        binary: bool,
    ) -> Self {
        let conv1 = Conv2d::new(
            ps,
            rng,
            &format!("{name}.conv1"),
            cin,
            cout,
            3,
            stride,
            binary,
            false,
        );
        let bn1 = BatchNorm2d::new(ps, &format!("{name}.bn1"), cout);
        let conv2 = Conv2d::new(
            ps,
            rng,
            &format!("{name}.conv2"),
            cout,
            cout,
            3,
            1,
            binary,
            false,
        );
        let bn2 = BatchNorm2d::new(ps, &format!("{name}.bn2"), cout);
        let down = (stride != 1 || cin != cout).then(|| {
            (
                Conv2d::new(
                    ps,
                    rng,
                    &format!("{name}.down"),
                    cin,
                    cout,
                    1,
                    stride,
                    binary,
                    false,
                ),
                BatchNorm2d::new(ps, &format!("{name}.down_bn"), cout),
            )
        });
        Self {
            conv1,
            bn1,
            act1: Tanh::default(),
            conv2,
            bn2,
            down,
        }
    }

    fn forward(&mut self, ps: &mut ParamStore, x: &Tensor, train: bool) -> Tensor {
        let h = self.conv1.forward(ps, x, train);
        let h = self.bn1.forward(ps, &h, train);
        let h = self.act1.forward(h, train);
        let y = self.conv2.forward(ps, &h, train);
        let mut y = self.bn2.forward(ps, &y, train);
        match &mut self.down {
            Some((conv, bn)) => {
                let s = conv.forward(ps, x, train);
                y.add_assign(&bn.forward(ps, &s, train));
            }
            None => y.add_assign(x),
        }
        y
    }

    fn backward(&mut self, ps: &mut ParamStore, dy: &Tensor) -> Tensor {
        let d = self.bn2.backward(ps, dy);
        let d = self.conv2.backward(ps, &d);
        let d = self.act1.backward(d);
        let d = self.bn1.backward(ps, &d);
        let mut dx = self.conv1.backward(ps, &d);
        match &mut self.down {
            Some((conv, bn)) => {
                let s = bn.backward(ps, dy);
                dx.add_assign(&conv.backward(ps, &s));
            }
            None => dx.add_assign(dy),
        }
        dx
    }
}

/// One pyramid level: pool, 1x1 conv, BN, tanh, upsample.
#[derive(Clone, Debug)]
pub struct PspBranch {
    /// Pooling to `bins x bins`.
    pub pool: AdaptiveAvgPool,
    /// 1x1 convolution.
    pub conv: Conv2d,
    /// Its batch norm.
    pub bn: BatchNorm2d,
    act: Tanh,
    up: Bilinear,
}

/// The PSP decoder (see the module docs).
#[derive(Clone, Debug)]
pub struct PspDecoder {
    /// The four pyramid levels.
    pub branches: Vec<PspBranch>,
    /// 3x3 convolution over the concatenation.
    pub fuse: Conv2d,
    /// Its batch norm.
    pub fuse_bn: BatchNorm2d,
    fuse_act: Tanh,
    in_c: usize,
}

impl PspDecoder {
    fn new(ps: &mut ParamStore, rng: &mut ChaCha8Rng, c: usize, binary: bool) -> Self {
        let bc = (c / 4).max(1);
        let branches = PSP_BINS
            .iter()
            .map(|&b| PspBranch {
                pool: AdaptiveAvgPool::new(b),
                conv: Conv2d::new(
                    ps,
                    rng,
                    &format!("psp.bin{b}.conv"),
                    c,
                    bc,
                    1,
                    1,
                    binary,
                    false,
                ),
                bn: BatchNorm2d::new(ps, &format!("psp.bin{b}.bn"), bc),
                act: Tanh::default(),
                up: Bilinear::default(),
            })
            .collect();
        let cat = c + PSP_BINS.len() * bc;
        let out = (c / 2).max(1);
        Self {
            branches,
            fuse: Conv2d::new(ps, rng, "psp.fuse", cat, out, 3, 1, binary, false),
            fuse_bn: BatchNorm2d::new(ps, "psp.fuse_bn", out),
            fuse_act: Tanh::default(),
            in_c: c,
        }
    }

    fn forward(&mut self, ps: &mut ParamStore, x: &Tensor, train: bool) -> Tensor {
        let mut levels = Vec::with_capacity(self.branches.len());
        for br in &mut self.branches {
            let p = br.pool.forward(x);
            let p = br.conv.forward(ps, &p, train);
            let p = br.bn.forward(ps, &p, train);
            let p = br.act.forward(p, train);
            br.up = Bilinear::new(p.h, p.w, x.h, x.w);
            levels.push(br.up.forward(&p));
        }
        let mut parts = vec![x];
        parts.extend(levels.iter());
        let cat = concat_channels(&parts);
        let y = self.fuse.forward(ps, &cat, train);
        let y = self.fuse_bn.forward(ps, &y, train);
        self.fuse_act.forward(y, train)
    }

    fn backward(&mut self, ps: &mut ParamStore, dy: &Tensor) -> Tensor {
        let d = self.fuse_act.backward(dy.clone());
        let d = self.fuse_bn.backward(ps, &d);
        let dcat = self.fuse.backward(ps, &d);
        let mut sizes = vec![self.in_c];
        sizes.extend(self.branches.iter().map(|b| b.conv.cout));
        let mut parts = split_channels(&dcat, &sizes).into_iter();
        let mut dx = parts.next().unwrap_or_default();
        for (br, dp) in self.branches.iter_mut().zip(parts) {
            let d = br.up.backward(&dp);
            let d = br.act.backward(d);
            let d = br.bn.backward(ps, &d);
            let d = br.conv.backward(ps, &d);
            dx.add_assign(&br.pool.backward(&d));
        }
        dx
    }
}

/// Binary-SegNet or its real-valued twin (see the module docs).
#[derive(Clone, Debug)]
pub struct SegNet {
    /// Stem convolution (real-valued).
    pub stem: Conv2d,
    /// Stem batch norm.
    pub stem_bn: BatchNorm2d,
    stem_act: Tanh,
    stem_pool: MaxPool2,
    /// The eight basic blocks, stage by stage.
    pub blocks: Vec<BasicBlock>,
    /// The PSP decoder.
    pub psp: PspDecoder,
    /// Classifier (real-valued, with bias).
    pub head: Conv2d,
    up: Bilinear,
}

impl SegNet {
    /// Builds the network; `binary_encoder` / `binary_decoder` choose binary convolutions.
    pub fn new(
        ps: &mut ParamStore,
        rng: &mut ChaCha8Rng,
        width: usize,
        binary_encoder: bool,
        binary_decoder: bool,
    ) -> Self {
        let mut stem = Conv2d::new(ps, rng, "stem.conv", 3, width, 3, 2, false, false);
        stem.input_grad = false;
        let stem_bn = BatchNorm2d::new(ps, "stem.bn", width);
        let mut blocks = Vec::new();
        let mut cin = width;
        for (s, &stride) in STAGE_STRIDES.iter().enumerate() {
            let cout = width << s;
            for b in 0..BLOCKS_PER_STAGE {
                let st = if b == 0 { stride } else { 1 };
                let name = format!("enc.s{}.b{b}", s + 1);
                blocks.push(BasicBlock::new(
                    ps,
                    rng,
                    &name,
                    cin,
                    cout,
                    st,
                    binary_encoder,
                ));
                cin = cout;
            }
        }
        let psp = PspDecoder::new(ps, rng, cin, binary_decoder);
        let head = Conv2d::new(ps, rng, "head.conv", psp.fuse.cout, 2, 1, 1, false, true);
        Self {
            stem,
            stem_bn,
            stem_act: Tanh::default(),
            stem_pool: MaxPool2::default(),
            blocks,
            psp,
            head,
            up: Bilinear::default(),
        }
    }

    /// Forward pass: `[n, 3, h, w]` normalised images to `[n, 2, h, w]` logits.
    pub fn forward(&mut self, ps: &mut ParamStore, x: &Tensor, train: bool) -> Tensor {
        let f = self.stem.forward(ps, x, train);
        let f = self.stem_bn.forward(ps, &f, train);
        let f = self.stem_act.forward(f, train);
        let mut f = self.stem_pool.forward(&f, train);
        for b in &mut self.blocks {
            f = b.forward(ps, &f, train);
        }
        let f = self.psp.forward(ps, &f, train);
        let logits = self.head.forward(ps, &f, train);
        self.up = Bilinear::new(logits.h, logits.w, x.h, x.w);
        self.up.forward(&logits)
    }

    /// Backward pass from the logits' gradient (input gradient discarded).
    pub fn backward(&mut self, ps: &mut ParamStore, dlogits: &Tensor) {
        let d = self.up.backward(dlogits);
        let d = self.head.backward(ps, &d);
        let mut d = self.psp.backward(ps, &d);
        for b in self.blocks.iter_mut().rev() {
            d = b.backward(ps, &d);
        }
        let d = self.stem_pool.backward(&d);
        let d = self.stem_act.backward(d);
        let d = self.stem_bn.backward(ps, &d);
        self.stem.backward(ps, &d);
    }
}
