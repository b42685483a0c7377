//! Pooling, bilinear resizing and channel concatenation, each with its backward pass.
//!
//! - [`MaxPool2`]: 2x2 max pooling, stride 2 (ResNet's stem pooling; floor for odd sizes).
//!   It keeps the flat index of every window's maximum, which [`MaxUnpool2`] (SegNet's
//!   decoder upsampling) puts values back at.
//! - [`AdaptiveAvgPool`]: average pooling to `b x b` bins, PyTorch's bin edges
//!   (`floor(i h / b)` to `ceil((i + 1) h / b)`): the PSP pyramid (bins 1, 2, 3, 6).
//! - [`Bilinear`]: bilinear resizing with `align_corners = false`; one [`Bilinear`] value
//!   holds the interpolation tables so the engine resizes without allocating.
//! - [`concat_channels`] / [`split_channels`]: the PSP concat and its gradient.
//! - [`pad_bottom_right`] / [`crop_top_left`]: zero padding up to a size and cropping back
//!   (FCN's input padding and output crop); each is the other's backward pass.

use super::super::tensor::Tensor;

/// 2x2 / stride-2 max pooling; keeps the argmax of each window (in training and in
/// evaluation: [`MaxUnpool2`] needs it in both).
#[derive(Clone, Debug, Default)]
pub struct MaxPool2 {
    argmax: Vec<usize>,
    in_shape: (usize, usize, usize, usize),
}

/// Max-pools one `[c, h, w]` image into `out` (`[c, h / 2, w / 2]`), writing the flat input
/// index of each maximum into `argmax` when given. Ties keep the first (row-major) element.
pub fn maxpool2_image(x: &[f32], c: usize, h: usize, w: usize, out: &mut [f32]) {
    let (ho, wo) = (h / 2, w / 2);
    for ch in 0..c {
        for oy in 0..ho {
            for ox in 0..wo {
                let base = ch * h * w + 2 * oy * w + 2 * ox;
                let m = x[base]
                    .max(x[base + 1])
                    .max(x[base + w].max(x[base + w + 1]));
                out[(ch * ho + oy) * wo + ox] = m;
            }
        }
    }
}

impl MaxPool2 {
    /// Forward pass; the indices are kept in training and evaluation alike (`_train` is
    /// there for symmetry with the other layers).
    pub fn forward(&mut self, x: &Tensor, _train: bool) -> Tensor {
        let (ho, wo) = (x.h / 2, x.w / 2);
        let mut out = Tensor::zeros(x.n, x.c, ho, wo);
        let mut argmax = vec![0; out.data.len()];
        for b in 0..x.n {
            let xi = x.item(b);
            for ch in 0..x.c {
                for oy in 0..ho {
                    for ox in 0..wo {
                        let base = ch * x.h * x.w + 2 * oy * x.w + 2 * ox;
                        let mut best = base;
                        for j in [base + 1, base + x.w, base + x.w + 1] {
                            if xi[j] > xi[best] {
                                best = j;
                            }
                        }
                        let o = ((b * x.c + ch) * ho + oy) * wo + ox;
                        out.data[o] = xi[best];
                        argmax[o] = b * x.item_len() + best;
                    }
                }
            }
        }
        self.argmax = argmax;
        self.in_shape = x.shape();
        out
    }

    /// The flat input index (`((b c + ch) h + y) w + x` of the input) of each output's
    /// maximum, from the last forward pass; ties keep the first (row-major) element.
    pub fn indices(&self) -> &[usize] {
        &self.argmax
    }

    /// `(n, c, h, w)` of the last forward pass's input.
    pub fn in_shape(&self) -> (usize, usize, usize, usize) {
        self.in_shape
    }

    /// Backward pass: each output gradient goes to its window's maximum.
    pub fn backward(&mut self, dy: &Tensor) -> Tensor {
        let (n, c, h, w) = self.in_shape;
        let mut dx = Tensor::zeros(n, c, h, w);
        for (&i, &d) in self.argmax.iter().zip(&dy.data) {
            dx.data[i] += d;
        }
        dx
    }
}

/// Max-unpooling (SegNet's decoder upsampling): every value of a `[n, c, h / 2, w / 2]`
/// map goes back to where its [`MaxPool2`] window's maximum was, in a `[n, c, h, w]` map
/// that is zero elsewhere. For odd `h` or `w` the last row or column (which the pooling
/// dropped) stays zero. Caches the indices for the backward pass.
#[derive(Clone, Debug, Default)]
pub struct MaxUnpool2 {
    argmax: Vec<usize>,
    in_shape: (usize, usize, usize, usize),
}

impl MaxUnpool2 {
    /// Forward pass: `x` has the shape of `pool`'s last output; the result that of its
    /// last input.
    pub fn forward(&mut self, x: &Tensor, pool: &MaxPool2) -> Tensor {
        let (n, c, h, w) = pool.in_shape();
        let idx = pool.indices();
        assert_eq!(
            x.data.len(),
            idx.len(),
            "unpool input is not the pooling's output"
        );
        let mut out = Tensor::zeros(n, c, h, w);
        for (&i, &v) in idx.iter().zip(&x.data) {
            out.data[i] = v;
        }
        self.argmax.clear();
        self.argmax.extend_from_slice(idx);
        self.in_shape = x.shape();
        out
    }

    /// Backward pass: each input's gradient is the output gradient where it was put.
    pub fn backward(&mut self, dy: &Tensor) -> Tensor {
        let (n, c, h, w) = self.in_shape;
        let data = self.argmax.iter().map(|&i| dy.data[i]).collect();
        Tensor::from_vec(n, c, h, w, data)
    }
}

/// Zero-pads `x` at the bottom and right to `h x w` (each at least `x`'s).
pub fn pad_bottom_right(x: &Tensor, h: usize, w: usize) -> Tensor {
    assert!(h >= x.h && w >= x.w, "pad to a smaller size");
    let mut out = Tensor::zeros(x.n, x.c, h, w);
    for (src, dst) in x.data.chunks(x.plane()).zip(out.data.chunks_mut(h * w)) {
        for (s, d) in src.chunks(x.w).zip(dst.chunks_mut(w)) {
            d[..x.w].copy_from_slice(s);
        }
    }
    out
}

/// The top-left `h x w` of every plane of `x` (each at most `x`'s).
pub fn crop_top_left(x: &Tensor, h: usize, w: usize) -> Tensor {
    assert!(h <= x.h && w <= x.w, "crop to a larger size");
    let mut out = Tensor::zeros(x.n, x.c, h, w);
    for (src, dst) in x.data.chunks(x.plane()).zip(out.data.chunks_mut(h * w)) {
        for (s, d) in src.chunks(x.w).zip(dst.chunks_mut(w)) {
            d.copy_from_slice(&s[..w]);
        }
    }
    out
}

/// PyTorch's adaptive-pooling bin `[start, end)` for bin `i` of `bins` over `len` cells.
pub fn adaptive_bin(i: usize, bins: usize, len: usize) -> (usize, usize) {
    (i * len / bins, ((i + 1) * len).div_ceil(bins))
}

/// Average-pools one `[c, h, w]` image to `[c, bins, bins]`.
pub fn adaptive_avg_pool_image(
    x: &[f32],
    c: usize,
    h: usize,
    w: usize,
    bins: usize,
    out: &mut [f32],
) {
    for ch in 0..c {
        for by in 0..bins {
            let (y0, y1) = adaptive_bin(by, bins, h);
            for bx in 0..bins {
                let (x0, x1) = adaptive_bin(bx, bins, w);
                let mut s = 0.0;
                for y in y0..y1 {
                    for xx in x0..x1 {
                        s += x[ch * h * w + y * w + xx];
                    }
                }
                out[(ch * bins + by) * bins + bx] = s / ((y1 - y0) * (x1 - x0)) as f32;
            }
        }
    }
}

/// [`adaptive_avg_pool_image`] of a pixel-major `[h, w, c]` image, into `[c, bins, bins]`:
/// the same sums in the same order (rows, then columns), so the same bits, but summed one
/// contiguous channel vector at a time. `acc` is scratch of at least `c` values.
#[allow(clippy::too_many_arguments)] // reason: image geometry plus two buffers, named at the call
pub fn adaptive_avg_pool_hwc(
    x: &[f32],
    c: usize,
    h: usize,
    w: usize,
    bins: usize,
    out: &mut [f32],
    acc: &mut [f32],
) {
    let acc = &mut acc[..c];
    for by in 0..bins {
        let (y0, y1) = adaptive_bin(by, bins, h);
        for bx in 0..bins {
            let (x0, x1) = adaptive_bin(bx, bins, w);
            acc.fill(0.0);
            for y in y0..y1 {
                for xx in x0..x1 {
                    let px = &x[(y * w + xx) * c..(y * w + xx + 1) * c];
                    for (a, &v) in acc.iter_mut().zip(px) {
                        *a += v;
                    }
                }
            }
            let n = ((y1 - y0) * (x1 - x0)) as f32;
            // The divisions over the contiguous sums (vectorised), then the strided stores.
            for a in acc.iter_mut() {
                *a /= n;
            }
            for (ch, &a) in acc.iter().enumerate() {
                out[(ch * bins + by) * bins + bx] = a;
            }
        }
    }
}

/// Adaptive average pooling to `bins x bins`.
#[derive(Clone, Debug)]
pub struct AdaptiveAvgPool {
    /// Output bins per side.
    pub bins: usize,
    in_shape: (usize, usize, usize, usize),
}

impl AdaptiveAvgPool {
    /// Pooling to `bins x bins`.
    pub fn new(bins: usize) -> Self {
        Self {
            bins,
            in_shape: (0, 0, 0, 0),
        }
    }

    /// Forward pass.
    pub fn forward(&mut self, x: &Tensor) -> Tensor {
        let b = self.bins;
        let mut out = Tensor::zeros(x.n, x.c, b, b);
        for i in 0..x.n {
            adaptive_avg_pool_image(x.item(i), x.c, x.h, x.w, b, out.item_mut(i));
        }
        self.in_shape = x.shape();
        out
    }

    /// Backward pass: each bin's gradient is spread evenly over its cells.
    pub fn backward(&mut self, dy: &Tensor) -> Tensor {
        let (n, c, h, w) = self.in_shape;
        let b = self.bins;
        let mut dx = Tensor::zeros(n, c, h, w);
        for i in 0..n {
            let (d, o) = (dy.item(i), dx.item_mut(i));
            for ch in 0..c {
                for by in 0..b {
                    let (y0, y1) = adaptive_bin(by, b, h);
                    for bx in 0..b {
                        let (x0, x1) = adaptive_bin(bx, b, w);
                        let g = d[(ch * b + by) * b + bx] / ((y1 - y0) * (x1 - x0)) as f32;
                        for y in y0..y1 {
                            for xx in x0..x1 {
                                o[ch * h * w + y * w + xx] += g;
                            }
                        }
                    }
                }
            }
        }
        dx
    }
}

/// Bilinear resizing from `h x w` to `ho x wo`, `align_corners = false`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Bilinear {
    /// Source height.
    pub h: usize,
    /// Source width.
    pub w: usize,
    /// Output height.
    pub ho: usize,
    /// Output width.
    pub wo: usize,
    rows: Vec<(usize, usize, f32)>,
    cols: Vec<(usize, usize, f32)>,
}

fn taps(src: usize, dst: usize) -> Vec<(usize, usize, f32)> {
    let scale = src as f32 / dst as f32;
    (0..dst)
        .map(|i| {
            let s = ((i as f32 + 0.5) * scale - 0.5).max(0.0);
            let i0 = (s as usize).min(src - 1);
            let i1 = (i0 + 1).min(src - 1);
            (i0, i1, s - i0 as f32)
        })
        .collect()
}

impl Bilinear {
    /// The tables for resizing `h x w` to `ho x wo`.
    pub fn new(h: usize, w: usize, ho: usize, wo: usize) -> Self {
        Self {
            h,
            w,
            ho,
            wo,
            rows: taps(h, ho),
            cols: taps(w, wo),
        }
    }

    /// Resizes one plane `src` (`h x w`) into `dst` (`ho x wo`).
    pub fn plane(&self, src: &[f32], dst: &mut [f32]) {
        let mut rows = vec![0.0; self.scratch_len()];
        self.plane_with(src, &mut rows, dst);
    }

    /// The length of the scratch buffer [`Bilinear::plane_with`] needs: `h * wo`.
    pub fn scratch_len(&self) -> usize {
        self.h * self.wo
    }

    /// [`Bilinear::plane`] without allocating: every source row is first resized across
    /// (into `rows`, `h x wo`), then each output row is one blend of two of them,
    /// contiguous and vectorisable. Each value is the same expression as the direct
    /// form's (`top = r0[x0] + fx (r0[x1] - r0[x0])`, likewise `bot`, then
    /// `top + fy (bot - top)`), so the bits are the same.
    pub fn plane_with(&self, src: &[f32], rows: &mut [f32], dst: &mut [f32]) {
        let (w, wo) = (self.w, self.wo);
        let rows = &mut rows[..self.h * wo];
        for (r, across) in src.chunks_exact(w).zip(rows.chunks_exact_mut(wo)) {
            for (o, &(x0, x1, fx)) in across.iter_mut().zip(&self.cols) {
                *o = r[x0] + fx * (r[x1] - r[x0]);
            }
        }
        for (out, &(y0, y1, fy)) in dst.chunks_exact_mut(wo).zip(&self.rows) {
            let (top, bot) = (&rows[y0 * wo..(y0 + 1) * wo], &rows[y1 * wo..(y1 + 1) * wo]);
            for ((o, &t), &b) in out.iter_mut().zip(top).zip(bot) {
                *o = t + fy * (b - t);
            }
        }
    }

    /// Resizes a pixel-major `[h, w, c]` map `src` into pixel-major `dst`, whose pixels
    /// are `stride` values apart, at offset `at` within each pixel. Every value is the
    /// expression [`Bilinear::plane`] evaluates, so the bits are the same; the inner loop
    /// runs over contiguous channels.
    pub fn pixels_hwc(&self, src: &[f32], c: usize, dst: &mut [f32], stride: usize, at: usize) {
        let px = |y: usize, x: usize| &src[(y * self.w + x) * c..(y * self.w + x + 1) * c];
        for (oy, &(y0, y1, fy)) in self.rows.iter().enumerate() {
            for (ox, &(x0, x1, fx)) in self.cols.iter().enumerate() {
                let (a0, a1, b0, b1) = (px(y0, x0), px(y0, x1), px(y1, x0), px(y1, x1));
                let o = (oy * self.wo + ox) * stride + at;
                for (i, o) in dst[o..o + c].iter_mut().enumerate() {
                    let top = a0[i] + fx * (a1[i] - a0[i]);
                    let bot = b0[i] + fx * (b1[i] - b0[i]);
                    *o = top + fy * (bot - top);
                }
            }
        }
    }

    /// Resizes every plane of a tensor.
    pub fn forward(&self, x: &Tensor) -> Tensor {
        let mut out = Tensor::zeros(x.n, x.c, self.ho, self.wo);
        let mut rows = vec![0.0; self.scratch_len()];
        for (s, d) in x
            .data
            .chunks(self.h * self.w)
            .zip(out.data.chunks_mut(self.ho * self.wo))
        {
            self.plane_with(s, &mut rows, d);
        }
        out
    }

    /// Backward pass: the transpose of the interpolation.
    pub fn backward(&self, dy: &Tensor) -> Tensor {
        let mut dx = Tensor::zeros(dy.n, dy.c, self.h, self.w);
        for (d, g) in dx
            .data
            .chunks_mut(self.h * self.w)
            .zip(dy.data.chunks(self.ho * self.wo))
        {
            for (oy, &(y0, y1, fy)) in self.rows.iter().enumerate() {
                for (ox, &(x0, x1, fx)) in self.cols.iter().enumerate() {
                    let v = g[oy * self.wo + ox];
                    let (top, bot) = (v * (1.0 - fy), v * fy);
                    d[y0 * self.w + x0] += top * (1.0 - fx);
                    d[y0 * self.w + x1] += top * fx;
                    d[y1 * self.w + x0] += bot * (1.0 - fx);
                    d[y1 * self.w + x1] += bot * fx;
                }
            }
        }
        dx
    }
}

/// Concatenates tensors of equal `n, h, w` along channels.
pub fn concat_channels(parts: &[&Tensor]) -> Tensor {
    let (n, h, w) = (parts[0].n, parts[0].h, parts[0].w);
    let c: usize = parts.iter().map(|p| p.c).sum();
    let mut out = Tensor::zeros(n, c, h, w);
    for b in 0..n {
        let mut off = 0;
        let o = out.item_mut(b);
        for p in parts {
            assert_eq!((p.n, p.h, p.w), (n, h, w), "concat shapes");
            let src = p.item(b);
            o[off..off + src.len()].copy_from_slice(src);
            off += src.len();
        }
    }
    out
}

/// Splits a gradient along channels into parts of `channels[i]` channels each.
pub fn split_channels(dy: &Tensor, channels: &[usize]) -> Vec<Tensor> {
    let mut parts: Vec<Tensor> = channels
        .iter()
        .map(|&c| Tensor::zeros(dy.n, c, dy.h, dy.w))
        .collect();
    for b in 0..dy.n {
        let src = dy.item(b);
        let mut off = 0;
        for p in &mut parts {
            let dst = p.item_mut(b);
            dst.copy_from_slice(&src[off..off + dst.len()]);
            off += dst.len();
        }
    }
    parts
}
