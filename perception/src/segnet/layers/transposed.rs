//! 2-D transposed convolution ("deconvolution", FCN's and IRDC-Net's learnt upsampling),
//! the adjoint of a [`Conv2d`](super::Conv2d) with the same kernel, stride and padding.
//!
//! Input `[n, cin, h, w]`, output `[n, cout, ho, wo]` with `ho = (h - 1) stride - 2 pad + k`
//! (PyTorch's `ConvTranspose2d` without output padding). Weight `[cin, cout, k, k]`,
//! PyTorch's layout: input value `x[ci, i, j]` adds `W[ci, co, ky, kx] x[ci, i, j]` to output
//! `[co, i stride + ky - pad, j stride + kx - pad]` where that lies inside the output. Each
//! image is one GEMM (`W^T x`, `[cout k k, h w]`) and a [`col2im`] onto the output; the
//! backward pass is [`im2col`] of the output gradient and two GEMMs.
//!
//! [`ConvTranspose2d::bilinear`] builds FCN's upsampling by an integer factor `f`: kernel
//! `2 f`, stride `f`, padding `f / 2` (so `ho = f h` for even `f`), the weights the
//! bilinear filter on the diagonal (channel to itself) and zero across channels. Away from
//! the border it reproduces bilinear resizing with `align_corners = false`
//! ([`Bilinear`](super::Bilinear)) in exact arithmetic; at the outermost `f / 2` rows and
//! columns it blends with the zero beyond the image where [`Bilinear`](super::Bilinear)
//! clamps. Batch items run in parallel and per-item weight gradients are summed in item
//! order, as in [`Conv2d`](super::Conv2d).

use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use super::super::matmul::matmul;
use super::super::param::{ParamId, ParamStore, kaiming_uniform};
use super::super::tensor::Tensor;
use super::conv::{ConvGeom, col2im, im2col};

/// A transposed convolution layer (see the module docs).
#[derive(Clone, Debug)]
pub struct ConvTranspose2d {
    /// Input channels.
    pub cin: usize,
    /// Output channels.
    pub cout: usize,
    /// Kernel size (square).
    pub k: usize,
    /// Stride: the upsampling factor.
    pub stride: usize,
    /// Padding removed from each side of the full output.
    pub pad: usize,
    /// Weight `[cin, cout, k, k]`.
    pub weight: ParamId,
    /// Optional bias `[cout]`.
    pub bias: Option<ParamId>,
    input: Tensor,
}

/// The bilinear upsampling filter of size `k` (FCN's `upsample_filt`): `(1 - |y - c| / f)
/// (1 - |x - c| / f)` with `f = ceil(k / 2)` and centre `c = f - 1` (odd `k`) or `f - 0.5`
/// (even `k`); `k * k` values, row-major.
pub fn bilinear_filter(k: usize) -> Vec<f32> {
    let f = k.div_ceil(2) as f32;
    let c = if k % 2 == 1 { f - 1.0 } else { f - 0.5 };
    let tap = |i: usize| 1.0 - (i as f32 - c).abs() / f;
    (0..k * k).map(|i| tap(i / k) * tap(i % k)).collect()
}

impl ConvTranspose2d {
    /// A new layer with Kaiming-uniform weights (fan-in `cin k k / stride^2`, the inputs
    /// that reach one output) and a zero bias. `k >= 1`, `stride >= 1` and `pad < k` are
    /// the caller's (each model's constants); a zero is taken as 1 and `pad` is capped.
    #[allow(clippy::too_many_arguments)] // reason: the layer's hyper-parameters, named at call sites
    pub fn new(
        ps: &mut ParamStore,
        rng: &mut ChaCha8Rng,
        name: &str,
        cin: usize,
        cout: usize,
        k: usize,
        stride: usize,
        pad: usize,
        bias: bool,
    ) -> Self {
        let (k, stride) = (k.max(1), stride.max(1));
        let len = cin * cout * k * k;
        let fan_in = (cin * k * k / (stride * stride)).max(1);
        let weight = ps.add(
            format!("{name}.weight"),
            vec![cin, cout, k, k],
            kaiming_uniform(rng, len, fan_in),
        );
        let bias = bias.then(|| ps.add(format!("{name}.bias"), vec![cout], vec![0.0; cout]));
        Self {
            cin,
            cout,
            k,
            stride,
            pad: pad.min(k - 1),
            weight,
            bias,
            input: Tensor::default(),
        }
    }

    /// FCN's learnt upsampling by `factor` (even, or 1) over `c` channels, initialised to
    /// bilinear interpolation (see the module docs); no bias. Draws nothing from a random
    /// generator.
    pub fn bilinear(ps: &mut ParamStore, name: &str, c: usize, factor: usize) -> Self {
        let f = factor.max(1);
        let k = 2 * f;
        let filt = bilinear_filter(k);
        let mut w = vec![0.0; c * c * k * k];
        for ch in 0..c {
            let at = (ch * c + ch) * k * k;
            w[at..at + k * k].copy_from_slice(&filt);
        }
        let weight = ps.add(format!("{name}.weight"), vec![c, c, k, k], w);
        Self {
            cin: c,
            cout: c,
            k,
            stride: f,
            pad: f / 2,
            weight,
            bias: None,
            input: Tensor::default(),
        }
    }

    /// Output `(ho, wo)` for an input of `h x w` (each at least 1).
    pub fn out_size(&self, h: usize, w: usize) -> (usize, usize) {
        let l = |len: usize| ((len.max(1) - 1) * self.stride + self.k).saturating_sub(2 * self.pad);
        (l(h), l(w))
    }

    /// The geometry of the forward convolution this layer is the adjoint of: from the
    /// `ho x wo` output back to the `h x w` input.
    fn geom(&self, h: usize, w: usize) -> ConvGeom {
        let (ho, wo) = self.out_size(h, w);
        ConvGeom {
            c: self.cout,
            h: ho,
            w: wo,
            k: self.k,
            stride: self.stride,
            pad: self.pad,
        }
    }

    /// Forward pass; caches the input when `train`.
    pub fn forward(&mut self, ps: &ParamStore, x: &Tensor, train: bool) -> Tensor {
        assert_eq!(x.c, self.cin, "transposed conv input channels");
        let g = self.geom(x.h, x.w);
        let (ho, wo) = (g.h, g.w);
        let rows = g.rows();
        let hw = x.plane();
        let (cin, wt) = (self.cin, ps.data(self.weight));
        let mut out = Tensor::zeros(x.n, self.cout, ho, wo);
        out.data
            .par_chunks_mut(self.cout * ho * wo)
            .zip(x.data.par_chunks(x.item_len()))
            .for_each(|(o, xi)| {
                let mut cols = vec![0.0; rows * hw];
                matmul(&mut cols, rows, hw, cin, wt, true, xi, false, false);
                col2im(&cols, &g, o);
            });
        if let Some(b) = self.bias {
            let b = ps.data(b);
            for item in out.data.chunks_mut(self.cout * ho * wo) {
                for (plane, &bc) in item.chunks_mut(ho * wo).zip(b) {
                    plane.iter_mut().for_each(|v| *v += bc);
                }
            }
        }
        if train {
            self.input = x.clone();
        }
        out
    }

    /// Backward pass: adds the weight (and bias) gradients into `ps`, returns the input
    /// gradient.
    pub fn backward(&mut self, ps: &mut ParamStore, dy: &Tensor) -> Tensor {
        let x = &self.input;
        let g = self.geom(x.h, x.w);
        assert_eq!(
            (dy.c, dy.h, dy.w),
            (self.cout, g.h, g.w),
            "transposed conv grad shape"
        );
        let (rows, hw, cin) = (g.rows(), x.plane(), self.cin);
        let wt = ps.data(self.weight).to_vec();
        let mut dx = x.zeros_like();
        let partial: Vec<Vec<f32>> = dx
            .data
            .par_chunks_mut(x.item_len())
            .zip(x.data.par_chunks(x.item_len()))
            .zip(dy.data.par_chunks(dy.item_len()))
            .map(|((dxi, xi), dyi)| {
                let mut cols = vec![0.0; rows * hw];
                im2col(dyi, &g, false, &mut cols);
                matmul(dxi, cin, hw, rows, &wt, false, &cols, false, false);
                let mut dw = vec![0.0; cin * rows];
                matmul(&mut dw, cin, rows, hw, xi, false, &cols, true, false);
                dw
            })
            .collect();
        let p = ps.get_mut(self.weight);
        for dw in &partial {
            for (a, b) in p.grad.iter_mut().zip(dw) {
                *a += b;
            }
        }
        if let Some(b) = self.bias {
            let plane = g.h * g.w;
            let p = ps.get_mut(b);
            for item in dy.data.chunks(dy.item_len()) {
                for (gb, pl) in p.grad.iter_mut().zip(item.chunks(plane)) {
                    *gb += pl.iter().sum::<f32>();
                }
            }
        }
        dx
    }
}
