//! 2-D convolution (groups = 1) via im2col + GEMM, real-valued or binary.
//!
//! Input `[n, cin, h, w]`, output `[n, cout, ho, wo]` with `ho = (h + 2 pad - k) / stride + 1`
//! (zero padding, PyTorch's convention). A binary convolution (Binary-SegNet Eq. 2 and 4)
//! convolves `sign(x)` with `alpha_c * sign(W_c)`, where `alpha_c` is the mean |W| of output
//! channel c (XNOR-Net's scaling); sign(0) = +1 as in Eq. 2. Its backward pass is the
//! straight-through estimator: the input gradient passes where |x| <= 1, and the weight
//! gradient is that of `alpha(W) * sign(W)` with sign's derivative taken as 1 where
//! |W| <= 1 and 0 elsewhere.
//!
//! A dilated (atrous) convolution ([`Conv2d::with_dilation`], DeepLab's ASPP) spaces its
//! taps `d` apart: `y[o] = sum_k W[k] x[o stride + k d - pad]` with padding `d (k / 2)`, so
//! a stride-1 3x3 keeps the spatial size; it builds its im2col matrix with
//! [`im2col_dilated`] (bounds checked per tap), and `d = 1` keeps the plain path.
//!
//! Batch items run in parallel on the current rayon pool; per-item weight gradients are
//! summed in item order, so results do not depend on the thread count.

use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use super::super::matmul::matmul;
use super::super::param::{ParamId, ParamStore, kaiming_uniform};
use super::super::tensor::Tensor;

/// Geometry of one convolution applied to one image.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ConvGeom {
    /// Input channels.
    pub c: usize,
    /// Input height.
    pub h: usize,
    /// Input width.
    pub w: usize,
    /// Kernel size (square).
    pub k: usize,
    /// Stride.
    pub stride: usize,
    /// Zero padding on each side.
    pub pad: usize,
}

impl ConvGeom {
    /// Output height.
    pub fn ho(&self) -> usize {
        (self.h + 2 * self.pad - self.k) / self.stride + 1
    }
    /// Output width.
    pub fn wo(&self) -> usize {
        (self.w + 2 * self.pad - self.k) / self.stride + 1
    }
    /// Rows of the im2col matrix, `c * k * k`.
    pub fn rows(&self) -> usize {
        self.c * self.k * self.k
    }
    /// Whether the convolution is a plain matrix product (1x1, stride 1, no padding).
    pub fn is_pointwise(&self) -> bool {
        self.k == 1 && self.stride == 1 && self.pad == 0
    }
}

/// sign(x) with sign(0) = +1 (Binary-SegNet Eq. 2).
pub fn sign(x: f32) -> f32 {
    if x >= 0.0 { 1.0 } else { -1.0 }
}

/// The output columns `lo..hi` whose input column `ox * stride + kx - pad` lies in the image.
pub fn valid_cols(g: &ConvGeom, kx: usize, wo: usize) -> (usize, usize) {
    let lo = g.pad.saturating_sub(kx).div_ceil(g.stride).min(wo);
    let hi = if g.w + g.pad > kx {
        ((g.w - 1 + g.pad - kx) / g.stride + 1).min(wo)
    } else {
        0
    };
    (lo, hi.max(lo))
}

/// Writes the im2col matrix `[c k k, ho wo]` of one image `x` (`[c, h, w]`) into `cols`,
/// applying [`sign`] to every in-image value when `binarize` (padding stays 0).
pub fn im2col(x: &[f32], g: &ConvGeom, binarize: bool, cols: &mut [f32]) {
    let (ho, wo) = (g.ho(), g.wo());
    for ci in 0..g.c {
        let plane = &x[ci * g.h * g.w..(ci + 1) * g.h * g.w];
        for ky in 0..g.k {
            for kx in 0..g.k {
                let row = (ci * g.k + ky) * g.k + kx;
                let dst = &mut cols[row * ho * wo..(row + 1) * ho * wo];
                let (lo, hi) = valid_cols(g, kx, wo);
                for oy in 0..ho {
                    let iy = (oy * g.stride + ky) as isize - g.pad as isize;
                    let out_row = &mut dst[oy * wo..(oy + 1) * wo];
                    if iy < 0 || iy >= g.h as isize {
                        out_row.fill(0.0);
                        continue;
                    }
                    let src = &plane[iy as usize * g.w..(iy as usize + 1) * g.w];
                    out_row[..lo].fill(0.0);
                    out_row[hi..].fill(0.0);
                    let first = lo * g.stride + kx - g.pad;
                    let valid = &mut out_row[lo..hi];
                    if g.stride == 1 {
                        valid.copy_from_slice(&src[first..first + valid.len()]);
                    } else {
                        for (i, o) in valid.iter_mut().enumerate() {
                            *o = src[first + i * g.stride];
                        }
                    }
                    if binarize {
                        valid.iter_mut().for_each(|v| *v = sign(*v));
                    }
                }
            }
        }
    }
}

/// Adds the im2col-shaped gradient `cols` back onto the image gradient `dx` (`[c, h, w]`).
pub fn col2im(cols: &[f32], g: &ConvGeom, dx: &mut [f32]) {
    let (ho, wo) = (g.ho(), g.wo());
    for ci in 0..g.c {
        let plane = &mut dx[ci * g.h * g.w..(ci + 1) * g.h * g.w];
        for ky in 0..g.k {
            for kx in 0..g.k {
                let row = (ci * g.k + ky) * g.k + kx;
                let src = &cols[row * ho * wo..(row + 1) * ho * wo];
                let (lo, hi) = valid_cols(g, kx, wo);
                for oy in 0..ho {
                    let iy = (oy * g.stride + ky) as isize - g.pad as isize;
                    if iy < 0 || iy >= g.h as isize || lo == hi {
                        continue;
                    }
                    let dst = &mut plane[iy as usize * g.w..(iy as usize + 1) * g.w];
                    let first = lo * g.stride + kx - g.pad;
                    let s = &src[oy * wo + lo..oy * wo + hi];
                    if g.stride == 1 {
                        for (d, &v) in dst[first..first + s.len()].iter_mut().zip(s) {
                            *d += v;
                        }
                    } else {
                        for (i, &v) in s.iter().enumerate() {
                            dst[first + i * g.stride] += v;
                        }
                    }
                }
            }
        }
    }
}

/// Output length of a convolution along one axis: `(len + 2 pad - d (k - 1) - 1) / stride
/// + 1` (0 when the dilated kernel does not fit the padded input).
pub fn dilated_len(len: usize, k: usize, stride: usize, pad: usize, d: usize) -> usize {
    let span = d * (k - 1) + 1;
    if len + 2 * pad < span {
        0
    } else {
        (len + 2 * pad - span) / stride + 1
    }
}

/// [`im2col`] with the kernel taps `d` apart (`g.k`, `g.stride`, `g.pad` as usual): row
/// `(ci k + ky) k + kx`, column `oy wo + ox` holds `x[ci, oy s + ky d - pad, ox s + kx d -
/// pad]`, or 0 outside the image.
pub fn im2col_dilated(x: &[f32], g: &ConvGeom, d: usize, cols: &mut [f32]) {
    let ho = dilated_len(g.h, g.k, g.stride, g.pad, d);
    let wo = dilated_len(g.w, g.k, g.stride, g.pad, d);
    for ci in 0..g.c {
        let plane = &x[ci * g.h * g.w..(ci + 1) * g.h * g.w];
        for ky in 0..g.k {
            for kx in 0..g.k {
                let row = (ci * g.k + ky) * g.k + kx;
                let dst = &mut cols[row * ho * wo..(row + 1) * ho * wo];
                for oy in 0..ho {
                    let iy = (oy * g.stride + ky * d) as isize - g.pad as isize;
                    let out_row = &mut dst[oy * wo..(oy + 1) * wo];
                    if iy < 0 || iy >= g.h as isize {
                        out_row.fill(0.0);
                        continue;
                    }
                    let src = &plane[iy as usize * g.w..(iy as usize + 1) * g.w];
                    for (ox, o) in out_row.iter_mut().enumerate() {
                        let ix = (ox * g.stride + kx * d) as isize - g.pad as isize;
                        *o = if ix >= 0 && ix < g.w as isize {
                            src[ix as usize]
                        } else {
                            0.0
                        };
                    }
                }
            }
        }
    }
}

/// The transpose of [`im2col_dilated`]: adds `cols` back onto the image gradient `dx`.
pub fn col2im_dilated(cols: &[f32], g: &ConvGeom, d: usize, dx: &mut [f32]) {
    let ho = dilated_len(g.h, g.k, g.stride, g.pad, d);
    let wo = dilated_len(g.w, g.k, g.stride, g.pad, d);
    for ci in 0..g.c {
        let plane = &mut dx[ci * g.h * g.w..(ci + 1) * g.h * g.w];
        for ky in 0..g.k {
            for kx in 0..g.k {
                let row = (ci * g.k + ky) * g.k + kx;
                let src = &cols[row * ho * wo..(row + 1) * ho * wo];
                for oy in 0..ho {
                    let iy = (oy * g.stride + ky * d) as isize - g.pad as isize;
                    if iy < 0 || iy >= g.h as isize {
                        continue;
                    }
                    let dst = &mut plane[iy as usize * g.w..(iy as usize + 1) * g.w];
                    for (ox, &v) in src[oy * wo..(oy + 1) * wo].iter().enumerate() {
                        let ix = (ox * g.stride + kx * d) as isize - g.pad as isize;
                        if ix >= 0 && ix < g.w as isize {
                            dst[ix as usize] += v;
                        }
                    }
                }
            }
        }
    }
}

/// XNOR-Net weight binarisation of `[cout, per]` weights: returns `alpha_c * sign(W)` and
/// the per-channel `alpha_c = mean |W_c|`.
pub fn binarize_weights(w: &[f32], cout: usize) -> (Vec<f32>, Vec<f32>) {
    let per = w.len() / cout;
    let mut wb = vec![0.0; w.len()];
    let mut alpha = vec![0.0; cout];
    for ((row, out), a) in w.chunks(per).zip(wb.chunks_mut(per)).zip(&mut alpha) {
        *a = row.iter().map(|v| v.abs()).sum::<f32>() / per as f32;
        for (o, &v) in out.iter_mut().zip(row) {
            *o = *a * sign(v);
        }
    }
    (wb, alpha)
}

/// Gradient of the weights given the gradient `gwb` of `alpha(W) * sign(W)`:
/// `dW_i = alpha g_i 1{|W_i| <= 1} + sign(W_i) / n * sum_j g_j sign(W_j)` per channel.
pub fn binarize_weights_backward(w: &[f32], alpha: &[f32], gwb: &[f32], gw: &mut [f32]) {
    let per = w.len() / alpha.len();
    for (c, &a) in alpha.iter().enumerate() {
        let r = c * per..(c + 1) * per;
        let dot: f32 = w[r.clone()]
            .iter()
            .zip(&gwb[r.clone()])
            .map(|(&v, &g)| g * sign(v))
            .sum();
        for i in r {
            let ste = if w[i].abs() <= 1.0 { 1.0 } else { 0.0 };
            gw[i] += a * gwb[i] * ste + sign(w[i]) * dot / per as f32;
        }
    }
}

/// A convolution layer (see the module docs).
#[derive(Clone, Debug)]
pub struct Conv2d {
    /// Input channels.
    pub cin: usize,
    /// Output channels.
    pub cout: usize,
    /// Kernel size (1 or 3).
    pub k: usize,
    /// Stride (1 or 2).
    pub stride: usize,
    /// Zero padding (`dilation * (k / 2)`).
    pub pad: usize,
    /// Spacing of the kernel taps (1: a plain convolution; see
    /// [`Conv2d::with_dilation`]).
    pub dilation: usize,
    /// Binary weights and activations (sign + STE).
    pub binary: bool,
    /// Weight `[cout, cin, k, k]`.
    pub weight: ParamId,
    /// Optional bias `[cout]` (only the real-valued heads have one; batch norm follows
    /// every other convolution).
    pub bias: Option<ParamId>,
    /// Whether backward computes the input gradient (false for a network's first layer).
    pub input_grad: bool,
    input: Tensor,
    wb: Vec<f32>,
    alpha: Vec<f32>,
}

impl Conv2d {
    /// A new layer with Kaiming-uniform weights and a zero bias.
    #[allow(clippy::too_many_arguments)] // reason: the layer's hyper-parameters, named at call sites
    pub fn new(
        ps: &mut ParamStore,
        rng: &mut ChaCha8Rng,
        name: &str,
        cin: usize,
        cout: usize,
        k: usize,
        stride: usize,
        binary: bool,
        bias: bool,
    ) -> Self {
        let len = cout * cin * k * k;
        let weight = ps.add(
            format!("{name}.weight"),
            vec![cout, cin, k, k],
            kaiming_uniform(rng, len, cin * k * k),
        );
        let bias = bias.then(|| ps.add(format!("{name}.bias"), vec![cout], vec![0.0; cout]));
        Self {
            cin,
            cout,
            k,
            stride,
            pad: k / 2,
            dilation: 1,
            binary,
            weight,
            bias,
            input_grad: true,
            input: Tensor::default(),
            wb: Vec::new(),
            alpha: Vec::new(),
        }
    }

    /// The same layer with its taps `d` apart (atrous convolution) and padding `d (k / 2)`,
    /// so that at stride 1 the output keeps the input's size. Real-valued only: a binary
    /// layer keeps `d = 1` (`d` is ignored there, as is `d = 0`).
    pub fn with_dilation(mut self, d: usize) -> Self {
        if !self.binary && d >= 1 {
            self.dilation = d;
            self.pad = d * (self.k / 2);
        }
        self
    }

    /// Output `(ho, wo)` for an input of `h x w`.
    pub fn out_size(&self, h: usize, w: usize) -> (usize, usize) {
        let l = |len| dilated_len(len, self.k, self.stride, self.pad, self.dilation);
        (l(h), l(w))
    }

    /// The geometry for an input of `h x w`.
    pub fn geom(&self, h: usize, w: usize) -> ConvGeom {
        ConvGeom {
            c: self.cin,
            h,
            w,
            k: self.k,
            stride: self.stride,
            pad: self.pad,
        }
    }

    /// Forward pass; caches what backward needs when `train`.
    pub fn forward(&mut self, ps: &ParamStore, x: &Tensor, train: bool) -> Tensor {
        assert_eq!(x.c, self.cin, "conv input channels");
        let g = self.geom(x.h, x.w);
        let (ho, wo) = self.out_size(x.h, x.w);
        let dil = self.dilation;
        let w = ps.data(self.weight);
        let (wb, alpha) = if self.binary {
            binarize_weights(w, self.cout)
        } else {
            (w.to_vec(), Vec::new())
        };
        let mut out = Tensor::zeros(x.n, self.cout, ho, wo);
        let (cout, binary) = (self.cout, self.binary);
        out.data
            .par_chunks_mut(cout * ho * wo)
            .zip(x.data.par_chunks(x.item_len()))
            .for_each(|(o, xi)| {
                if g.is_pointwise() && !binary {
                    matmul(o, cout, ho * wo, g.c, &wb, false, xi, false, false);
                } else {
                    let mut cols = vec![0.0; g.rows() * ho * wo];
                    if dil > 1 {
                        im2col_dilated(xi, &g, dil, &mut cols);
                    } else {
                        im2col(xi, &g, binary, &mut cols);
                    }
                    matmul(o, cout, ho * wo, g.rows(), &wb, false, &cols, false, false);
                }
            });
        if let Some(b) = self.bias {
            let b = ps.data(b);
            for item in out.data.chunks_mut(cout * ho * wo) {
                for (plane, &bc) in item.chunks_mut(ho * wo).zip(b) {
                    plane.iter_mut().for_each(|v| *v += bc);
                }
            }
        }
        if train {
            self.input = x.clone();
            self.wb = wb;
            self.alpha = alpha;
        }
        out
    }

    /// Backward pass: adds weight (and bias) gradients into `ps`, returns the input gradient.
    pub fn backward(&mut self, ps: &mut ParamStore, dy: &Tensor) -> Tensor {
        let x = &self.input;
        let g = self.geom(x.h, x.w);
        let (ho, wo) = self.out_size(x.h, x.w);
        let dil = self.dilation;
        assert_eq!((dy.c, dy.h, dy.w), (self.cout, ho, wo), "conv grad shape");
        let (cout, binary, wb, need_dx) = (self.cout, self.binary, &self.wb, self.input_grad);
        let rows = g.rows();
        let mut dx = x.zeros_like();
        let partial: Vec<Vec<f32>> = dx
            .data
            .par_chunks_mut(x.item_len())
            .zip(x.data.par_chunks(x.item_len()))
            .zip(dy.data.par_chunks(dy.item_len()))
            .map(|((dxi, xi), dyi)| {
                let mut dw = vec![0.0; cout * rows];
                if g.is_pointwise() && !binary {
                    matmul(&mut dw, cout, rows, ho * wo, dyi, false, xi, true, false);
                    if need_dx {
                        matmul(dxi, rows, ho * wo, cout, wb, true, dyi, false, false);
                    }
                } else {
                    let mut cols = vec![0.0; rows * ho * wo];
                    if dil > 1 {
                        im2col_dilated(xi, &g, dil, &mut cols);
                    } else {
                        im2col(xi, &g, binary, &mut cols);
                    }
                    matmul(&mut dw, cout, rows, ho * wo, dyi, false, &cols, true, false);
                    if need_dx {
                        matmul(&mut cols, rows, ho * wo, cout, wb, true, dyi, false, false);
                        if dil > 1 {
                            col2im_dilated(&cols, &g, dil, dxi);
                        } else {
                            col2im(&cols, &g, dxi);
                        }
                    }
                }
                if binary {
                    for (d, &v) in dxi.iter_mut().zip(xi) {
                        if v.abs() > 1.0 {
                            *d = 0.0;
                        }
                    }
                }
                dw
            })
            .collect();
        let mut gwb = vec![0.0; cout * rows];
        for dw in &partial {
            for (a, b) in gwb.iter_mut().zip(dw) {
                *a += b;
            }
        }
        if binary {
            let w = ps.data(self.weight).to_vec();
            let p = ps.get_mut(self.weight);
            binarize_weights_backward(&w, &self.alpha, &gwb, &mut p.grad);
        } else {
            let p = ps.get_mut(self.weight);
            for (a, b) in p.grad.iter_mut().zip(&gwb) {
                *a += b;
            }
        }
        if let Some(b) = self.bias {
            let p = ps.get_mut(b);
            for item in dy.data.chunks(dy.item_len()) {
                for (gb, plane) in p.grad.iter_mut().zip(item.chunks(ho * wo)) {
                    *gb += plane.iter().sum::<f32>();
                }
            }
        }
        dx
    }
}
