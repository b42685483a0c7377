//! EDRSNet (edrsnet-uav-road-following.txt, Section III-A to III-D): a dual-branch encoder,
//! a context ("main") branch down to stride 64 with a pyramid-pooling module (LDAPPM) and an
//! edge branch at stride 8 fed by the main branch, fused by addition into a light
//! segmentation head; an auxiliary edge head, used only in training, predicts the road
//! boundary (supervised by [`edge_aware_loss`](super::super::loss::edge_aware_loss)).
//!
//! Channels are multiples of the width `w`; `w = 32` gives the paper's channels (MDM 64,
//! main branch 512, edge branch 32 -> 128, LDAPPM 128), `w = 16` (the default) a quarter
//! of its multiply-adds. Shapes for a 3x96x128 input (every stride-2 convolution halves
//! rounding up, `ceil(h / 2)`, so any size from 1x1 up works):
//!
//! - **MDM** (multi-scale downsampling): conv 3x3/2 3 -> w/2 (48x64), conv 3x3/2 -> w
//!   (24x32), a basic block, conv 3x3/2 -> 2w (12x16), a basic block: `2w x H/8 x W/8`.
//!   A basic block is ResNet's: conv 3x3 + BN + ReLU, conv 3x3 + BN, plus the input (through
//!   a 1x1 conv + BN when the channels change), ReLU.
//! - **Main branch**: three stages, each a 1x1/2 downsampling conv (+ BN + ReLU, the
//!   paper's "1x1 convolutions with stride 2") and a block: basic 2w -> 4w (6x8), basic
//!   4w -> 8w (3x4), bottleneck 8w -> 16w (2x2, stride 64). A bottleneck is 1x1 to
//!   `cout / 4`, 3x3, 1x1 back to `cout` (expand-squeeze-expand), each + BN (+ ReLU), plus
//!   the input (projected), ReLU.
//! - **Edge branch** at stride 8: conv 1x1 2w -> w (the paper's "compressed to 32"); the
//!   first main stage's output, resized by a "Resize Block" (1x1 conv 4w -> w + BN,
//!   bilinear up to stride 8) is added; a basic block w -> 2w; the second main stage's
//!   output, resized the same way (8w -> 2w), is added; a bottleneck 2w -> 4w (the paper's
//!   128): `4w x H/8 x W/8`.
//! - **LDAPPM** on the `16w x H/64` map, `b = 4w` channels: y0 = conv 1x1 of the map;
//!   for each pooled level (adaptive average pooling to 2x2, then to 1x1), conv 1x1 of the
//!   pooled map, bilinear back to H/64, plus the previous level's output, conv 3x3: the
//!   cascaded progressive fusion; concat(y0, y1, y2) compressed by 1x1 to b, plus a 1x1
//!   shortcut of the map, ReLU; conv 3x3, bilinear up to stride 8: `4w x H/8 x W/8`.
//! - **Fusion and M-Head**: LDAPPM output + edge-branch output (element-wise), conv 3x3
//!   4w -> 2w + BN + ReLU, conv 1x1 -> 2 with bias, bilinear (x8) to the input size.
//! - **Edge head** (training only): conv 1x1 4w -> 2 with bias on the edge-branch output,
//!   bilinear to the input size: two logits per pixel (not-edge, edge), kept for
//!   [`Edrsnet::edge_logits`]; inference does not compute it.
//!
//! Every upsampling is fixed bilinear (`align_corners = false`), as in the paper.

use rand_chacha::ChaCha8Rng;

use super::super::layers::{
    AdaptiveAvgPool, BatchNorm2d, Bilinear, Conv2d, Relu, concat_channels, split_channels,
};
use super::super::param::ParamStore;
use super::super::tensor::Tensor;

/// The output stride of the context branch (the LDAPPM input).
pub const CONTEXT_STRIDE: usize = 64;
/// The output stride of the MDM and of the edge branch.
pub const DETAIL_STRIDE: usize = 8;
/// The adaptive-pooling bins of the LDAPPM's pooled levels, finest first.
pub const POOL_BINS: [usize; 2] = [2, 1];

/// What follows a [`Unit`]'s convolution.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Post {
    /// Batch norm, ReLU.
    BnRelu,
    /// Batch norm only (before a residual sum).
    Bn,
    /// Nothing; the convolution has a bias (the heads).
    Bias,
}

/// Convolution `k x k` (padding `k / 2`) + what [`Post`] says; counts its multiply-adds.
#[derive(Clone, Debug)]
struct Unit {
    conv: Conv2d,
    bn: Option<BatchNorm2d>,
    relu: Option<Relu>,
    macs: u64,
}

impl Unit {
    fn new(
        ps: &mut ParamStore,
        rng: &mut ChaCha8Rng,
        name: &str,
        (cin, cout): (usize, usize),
        k: usize,
        stride: usize,
        post: Post,
    ) -> Self {
        let bias = post == Post::Bias;
        let conv = Conv2d::new(
            ps,
            rng,
            &format!("{name}.conv"),
            cin,
            cout,
            k,
            stride,
            false,
            bias,
        );
        Self {
            conv,
            bn: (!bias).then(|| BatchNorm2d::new(ps, &format!("{name}.bn"), cout)),
            relu: (post == Post::BnRelu).then(Relu::default),
            macs: 0,
        }
    }

    fn forward(&mut self, ps: &mut ParamStore, x: &Tensor, train: bool) -> Tensor {
        let mut y = self.conv.forward(ps, x, train);
        self.macs = (self.conv.cin * self.conv.k * self.conv.k * y.item_len()) as u64;
        if let Some(bn) = &mut self.bn {
            y = bn.forward(ps, &y, train);
        }
        if let Some(relu) = &mut self.relu {
            y = relu.forward(y, train);
        }
        y
    }

    fn backward(&mut self, ps: &mut ParamStore, dy: &Tensor) -> Tensor {
        let mut d = dy.clone();
        if let Some(relu) = &mut self.relu {
            d = relu.backward(d);
        }
        if let Some(bn) = &mut self.bn {
            d = bn.backward(ps, &d);
        }
        self.conv.backward(ps, &d)
    }
}

/// A residual block: basic (two 3x3) or bottleneck (1x1, 3x3, 1x1).
#[derive(Clone, Debug)]
struct Block {
    body: Vec<Unit>,
    shortcut: Option<Unit>,
    relu: Relu,
}

impl Block {
    /// ResNet's basic block `cin -> cout` at stride 1.
    fn basic(
        ps: &mut ParamStore,
        rng: &mut ChaCha8Rng,
        name: &str,
        cin: usize,
        cout: usize,
    ) -> Self {
        let body = vec![
            Unit::new(
                ps,
                rng,
                &format!("{name}.conv1"),
                (cin, cout),
                3,
                1,
                Post::BnRelu,
            ),
            Unit::new(
                ps,
                rng,
                &format!("{name}.conv2"),
                (cout, cout),
                3,
                1,
                Post::Bn,
            ),
        ];
        Self::with_shortcut(ps, rng, name, cin, cout, body)
    }

    /// The bottleneck block `cin -> cout / 4 -> cout / 4 -> cout` at stride 1.
    fn bottleneck(
        ps: &mut ParamStore,
        rng: &mut ChaCha8Rng,
        name: &str,
        cin: usize,
        cout: usize,
    ) -> Self {
        let mid = (cout / 4).max(1);
        let body = vec![
            Unit::new(
                ps,
                rng,
                &format!("{name}.conv1"),
                (cin, mid),
                1,
                1,
                Post::BnRelu,
            ),
            Unit::new(
                ps,
                rng,
                &format!("{name}.conv2"),
                (mid, mid),
                3,
                1,
                Post::BnRelu,
            ),
            Unit::new(
                ps,
                rng,
                &format!("{name}.conv3"),
                (mid, cout),
                1,
                1,
                Post::Bn,
            ),
        ];
        Self::with_shortcut(ps, rng, name, cin, cout, body)
    }

    fn with_shortcut(
        ps: &mut ParamStore,
        rng: &mut ChaCha8Rng,
        name: &str,
        cin: usize,
        cout: usize,
        body: Vec<Unit>,
    ) -> Self {
        let shortcut = (cin != cout).then(|| {
            Unit::new(
                ps,
                rng,
                &format!("{name}.shortcut"),
                (cin, cout),
                1,
                1,
                Post::Bn,
            )
        });
        Self {
            body,
            shortcut,
            relu: Relu::default(),
        }
    }

    fn forward(&mut self, ps: &mut ParamStore, x: &Tensor, train: bool) -> Tensor {
        let mut h = x.clone();
        for u in &mut self.body {
            h = u.forward(ps, &h, train);
        }
        match &mut self.shortcut {
            Some(s) => h.add_assign(&s.forward(ps, x, train)),
            None => h.add_assign(x),
        }
        self.relu.forward(h, train)
    }

    fn backward(&mut self, ps: &mut ParamStore, dy: &Tensor) -> Tensor {
        let d = self.relu.backward(dy.clone());
        let mut dx = d.clone();
        for u in self.body.iter_mut().rev() {
            dx = u.backward(ps, &dx);
        }
        match &mut self.shortcut {
            Some(s) => dx.add_assign(&s.backward(ps, &d)),
            None => dx.add_assign(&d),
        }
        dx
    }

    fn macs(&self) -> u64 {
        self.body.iter().chain(&self.shortcut).map(|u| u.macs).sum()
    }
}

/// The Low-Channel Deep Aggregation Pyramid Pooling Module (see the module docs).
#[derive(Clone, Debug)]
struct Ldappm {
    scale0: Unit,
    pools: Vec<AdaptiveAvgPool>,
    pooled: Vec<Unit>,
    ups: Vec<Bilinear>,
    fuse: Vec<Unit>,
    compress: Unit,
    shortcut: Unit,
    relu: Relu,
    out: Unit,
    up_out: Bilinear,
    b: usize,
}

impl Ldappm {
    fn new(ps: &mut ParamStore, rng: &mut ChaCha8Rng, cin: usize, b: usize) -> Self {
        let levels = POOL_BINS.len();
        let mut pooled = Vec::new();
        let mut fuse = Vec::new();
        for (l, bins) in POOL_BINS.iter().enumerate() {
            let name = format!("ldappm.pool{bins}");
            pooled.push(Unit::new(ps, rng, &name, (cin, b), 1, 1, Post::BnRelu));
            let name = format!("ldappm.fuse{l}");
            fuse.push(Unit::new(ps, rng, &name, (b, b), 3, 1, Post::BnRelu));
        }
        Self {
            scale0: Unit::new(ps, rng, "ldappm.scale0", (cin, b), 1, 1, Post::BnRelu),
            pools: POOL_BINS.iter().map(|&n| AdaptiveAvgPool::new(n)).collect(),
            pooled,
            ups: vec![Bilinear::default(); levels],
            fuse,
            compress: Unit::new(
                ps,
                rng,
                "ldappm.compress",
                ((levels + 1) * b, b),
                1,
                1,
                Post::Bn,
            ),
            shortcut: Unit::new(ps, rng, "ldappm.shortcut", (cin, b), 1, 1, Post::Bn),
            relu: Relu::default(),
            out: Unit::new(ps, rng, "ldappm.out", (b, b), 3, 1, Post::BnRelu),
            up_out: Bilinear::default(),
            b,
        }
    }

    /// `[n, cin, h, w]` to `[n, b, ho, wo]`.
    fn forward(
        &mut self,
        ps: &mut ParamStore,
        x: &Tensor,
        (ho, wo): (usize, usize),
        train: bool,
    ) -> Tensor {
        let mut ys = vec![self.scale0.forward(ps, x, train)];
        for l in 0..self.pools.len() {
            let p = self.pools[l].forward(x);
            let q = self.pooled[l].forward(ps, &p, train);
            self.ups[l] = Bilinear::new(q.h, q.w, x.h, x.w);
            let mut u = self.ups[l].forward(&q);
            u.add_assign(&ys[l]);
            ys.push(self.fuse[l].forward(ps, &u, train));
        }
        let parts: Vec<&Tensor> = ys.iter().collect();
        let mut c = self.compress.forward(ps, &concat_channels(&parts), train);
        c.add_assign(&self.shortcut.forward(ps, x, train));
        let c = self.relu.forward(c, train);
        let o = self.out.forward(ps, &c, train);
        self.up_out = Bilinear::new(o.h, o.w, ho, wo);
        self.up_out.forward(&o)
    }

    fn backward(&mut self, ps: &mut ParamStore, dy: &Tensor) -> Tensor {
        let d = self.up_out.backward(dy);
        let d = self.out.backward(ps, &d);
        let d = self.relu.backward(d);
        let mut dx = self.shortcut.backward(ps, &d);
        let dcat = self.compress.backward(ps, &d);
        let mut dys = split_channels(&dcat, &vec![self.b; self.pools.len() + 1]);
        for l in (0..self.pools.len()).rev() {
            let du = self.fuse[l].backward(ps, &dys[l + 1]);
            dys[l].add_assign(&du);
            let dq = self.ups[l].backward(&du);
            let dp = self.pooled[l].backward(ps, &dq);
            dx.add_assign(&self.pools[l].backward(&dp));
        }
        dx.add_assign(&self.scale0.backward(ps, &dys[0]));
        dx
    }

    fn macs(&self) -> u64 {
        [&self.scale0, &self.compress, &self.shortcut, &self.out]
            .into_iter()
            .chain(&self.pooled)
            .chain(&self.fuse)
            .map(|u| u.macs)
            .sum()
    }
}

/// EDRSNet (see the module docs).
#[derive(Clone, Debug)]
pub struct Edrsnet {
    mdm: Vec<Unit>,
    mdm_blocks: Vec<Block>,
    main_down: Vec<Unit>,
    main_blocks: Vec<Block>,
    edge_in: Unit,
    resize: Vec<Unit>,
    resize_up: Vec<Bilinear>,
    edge_blocks: Vec<Block>,
    ldappm: Ldappm,
    head: Vec<Unit>,
    up_out: Bilinear,
    edge_head: Unit,
    edge_up: Bilinear,
    edge_logits: Option<Tensor>,
}

impl Edrsnet {
    /// Builds the network for base width `width` (at least 1).
    pub fn new(ps: &mut ParamStore, rng: &mut ChaCha8Rng, width: usize) -> Self {
        let w = width.max(1);
        let half = (w / 2).max(1);
        let mut mdm = vec![
            Unit::new(ps, rng, "mdm.down1", (3, half), 3, 2, Post::BnRelu),
            Unit::new(ps, rng, "mdm.down2", (half, w), 3, 2, Post::BnRelu),
            Unit::new(ps, rng, "mdm.down3", (w, 2 * w), 3, 2, Post::BnRelu),
        ];
        mdm[0].conv.input_grad = false;
        let mdm_blocks = vec![
            Block::basic(ps, rng, "mdm.block2", w, w),
            Block::basic(ps, rng, "mdm.block3", 2 * w, 2 * w),
        ];
        let mut main_down = Vec::new();
        for (s, c) in [2 * w, 4 * w, 8 * w].into_iter().enumerate() {
            let name = format!("main.s{s}.down");
            main_down.push(Unit::new(ps, rng, &name, (c, c), 1, 2, Post::BnRelu));
        }
        let main_blocks = vec![
            Block::basic(ps, rng, "main.s0.block", 2 * w, 4 * w),
            Block::basic(ps, rng, "main.s1.block", 4 * w, 8 * w),
            Block::bottleneck(ps, rng, "main.s2.block", 8 * w, 16 * w),
        ];
        let edge_in = Unit::new(ps, rng, "edge.compress", (2 * w, w), 1, 1, Post::BnRelu);
        let resize = vec![
            Unit::new(ps, rng, "edge.resize0", (4 * w, w), 1, 1, Post::Bn),
            Unit::new(ps, rng, "edge.resize1", (8 * w, 2 * w), 1, 1, Post::Bn),
        ];
        let edge_blocks = vec![
            Block::basic(ps, rng, "edge.block0", w, 2 * w),
            Block::bottleneck(ps, rng, "edge.block1", 2 * w, 4 * w),
        ];
        let ldappm = Ldappm::new(ps, rng, 16 * w, 4 * w);
        let head = vec![
            Unit::new(ps, rng, "head.conv", (4 * w, 2 * w), 3, 1, Post::BnRelu),
            Unit::new(ps, rng, "head.score", (2 * w, 2), 1, 1, Post::Bias),
        ];
        let edge_head = Unit::new(ps, rng, "edge_head.score", (4 * w, 2), 1, 1, Post::Bias);
        Self {
            mdm,
            mdm_blocks,
            main_down,
            main_blocks,
            edge_in,
            resize,
            resize_up: vec![Bilinear::default(); 2],
            edge_blocks,
            ldappm,
            head,
            up_out: Bilinear::default(),
            edge_head,
            edge_up: Bilinear::default(),
            edge_logits: None,
        }
    }

    /// Forward pass: `[n, 3, h, w]` to `[n, 2, h, w]` segmentation logits. In training the
    /// edge head runs too ([`Edrsnet::edge_logits`]).
    pub fn forward(&mut self, ps: &mut ParamStore, x: &Tensor, train: bool) -> Tensor {
        // MDM: down, down, block, down, block.
        let mut f = self.mdm[0].forward(ps, x, train);
        f = self.mdm[1].forward(ps, &f, train);
        f = self.mdm_blocks[0].forward(ps, &f, train);
        f = self.mdm[2].forward(ps, &f, train);
        let detail = self.mdm_blocks[1].forward(ps, &f, train);
        // Main branch, keeping each stage's output for the edge branch.
        let mut stages = Vec::with_capacity(3);
        let mut m = detail.clone();
        for (down, block) in self.main_down.iter_mut().zip(&mut self.main_blocks) {
            m = down.forward(ps, &m, train);
            m = block.forward(ps, &m, train);
            stages.push(m.clone());
        }
        // Edge branch with the main branch resized into it.
        let mut e = self.edge_in.forward(ps, &detail, train);
        for (s, block) in self.edge_blocks.iter_mut().enumerate() {
            let r = self.resize[s].forward(ps, &stages[s], train);
            self.resize_up[s] = Bilinear::new(r.h, r.w, e.h, e.w);
            e.add_assign(&self.resize_up[s].forward(&r));
            e = block.forward(ps, &e, train);
        }
        // Context, fusion, head.
        let mut fused = self.ldappm.forward(ps, &m, (e.h, e.w), train);
        fused.add_assign(&e);
        let mut s = self.head[0].forward(ps, &fused, train);
        s = self.head[1].forward(ps, &s, train);
        self.up_out = Bilinear::new(s.h, s.w, x.h, x.w);
        self.edge_logits = None;
        self.edge_head.macs = 0;
        if train {
            let z = self.edge_head.forward(ps, &e, train);
            self.edge_up = Bilinear::new(z.h, z.w, x.h, x.w);
            self.edge_logits = Some(self.edge_up.forward(&z));
        }
        self.up_out.forward(&s)
    }

    /// The edge head's `[n, 2, h, w]` logits (not-edge, edge) from the last training
    /// forward pass; `None` after an evaluation pass.
    pub fn edge_logits(&self) -> Option<&Tensor> {
        self.edge_logits.as_ref()
    }

    /// Backward pass from the segmentation logits' gradient and, when given, the edge
    /// logits' gradient (same shape); the last forward pass must have been a training one.
    pub fn backward(&mut self, ps: &mut ParamStore, dlogits: &Tensor, dedge: Option<&Tensor>) {
        let d = self.up_out.backward(dlogits);
        let d = self.head[1].backward(ps, &d);
        let dfused = self.head[0].backward(ps, &d);
        let mut de = dfused.clone();
        if let Some(g) = dedge {
            let dz = self.edge_up.backward(g);
            de.add_assign(&self.edge_head.backward(ps, &dz));
        }
        let mut dm = self.ldappm.backward(ps, &dfused);
        let mut dstages = Vec::with_capacity(2);
        for s in (0..self.edge_blocks.len()).rev() {
            de = self.edge_blocks[s].backward(ps, &de);
            let dr = self.resize_up[s].backward(&de);
            dstages.push(self.resize[s].backward(ps, &dr));
        }
        dstages.reverse();
        let mut ddetail = self.edge_in.backward(ps, &de);
        for s in (0..self.main_blocks.len()).rev() {
            if let Some(g) = dstages.get(s) {
                dm.add_assign(g);
            }
            dm = self.main_blocks[s].backward(ps, &dm);
            dm = self.main_down[s].backward(ps, &dm);
        }
        ddetail.add_assign(&dm);
        let mut d = self.mdm_blocks[1].backward(ps, &ddetail);
        d = self.mdm[2].backward(ps, &d);
        d = self.mdm_blocks[0].backward(ps, &d);
        d = self.mdm[1].backward(ps, &d);
        self.mdm[0].backward(ps, &d);
    }

    /// Multiply-adds of the convolutions in the last forward pass (the edge head's only
    /// when it was a training pass).
    pub fn last_forward_macs(&self) -> u64 {
        let units: u64 = self
            .mdm
            .iter()
            .chain(&self.main_down)
            .chain(&self.resize)
            .chain(&self.head)
            .chain([&self.edge_in, &self.edge_head])
            .map(|u| u.macs)
            .sum();
        let blocks: u64 = self
            .mdm_blocks
            .iter()
            .chain(&self.main_blocks)
            .chain(&self.edge_blocks)
            .map(Block::macs)
            .sum();
        units + blocks + self.ldappm.macs()
    }
}
