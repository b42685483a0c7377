//! Real-valued convolution for inference, batch norm already folded into weights and bias,
//! into preallocated buffers. Two backends:
//! - [`Backend::Direct`]: im2col then a register-blocked product ([`dense`]); no
//!   allocation at all. Used for the stem and the head, which every architecture has.
//! - [`Backend::Gemm`]: im2col + the `gemm` crate, several times faster on wide layers, but
//!   gemm 0.19 allocates its packing buffer inside larger products. Used for the twin's
//!   encoder and decoder, so that its timing is that of a good f32 implementation.
//!
//! The reference implementation uses the same layers with the same backends, so that the
//! engine and the reference differ only in how they compute binary layers.

use super::super::layers::ConvGeom;
use super::super::layers::conv::{im2col, valid_cols};
use super::super::matmul::matmul;
use super::dense::{PaddedPlanes, conv3x3_s2_available, dense};
use super::fold::{FoldedConv, FoldedKind};

/// How a [`RealConv`] multiplies (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Backend {
    /// im2col + a register-blocked product, allocation-free.
    Direct,
    /// im2col + gemm.
    Gemm,
}

/// A folded real-valued convolution with its im2col scratch buffer.
#[derive(Clone, Debug)]
pub struct RealConv {
    backend: Backend,
    geom: ConvGeom,
    cout: usize,
    weight: Vec<f32>,
    bias: Vec<f32>,
    cols: Vec<f32>,
    /// Parity-split normalised planes for [`RealConv::run_rgb`].
    phases: Vec<f32>,
    /// The same planes with a zero border, for the direct 3x3 / 2 product
    /// ([`super::dense::conv3x3_s2`]); empty unless that kernel runs.
    padded: Vec<f32>,
}

impl RealConv {
    /// Prepares `f` for an `h x w` input; `None` if `f` is binary.
    pub fn new(f: &FoldedConv, h: usize, w: usize, backend: Backend) -> Option<Self> {
        let FoldedKind::Real { weight, bias } = &f.kind else {
            return None;
        };
        Some(Self::from_parts(f, weight, bias, h, w, backend))
    }

    /// Prepares the geometry of `f` with the given folded weights and bias.
    pub fn from_parts(
        f: &FoldedConv,
        weight: &[f32],
        bias: &[f32],
        h: usize,
        w: usize,
        backend: Backend,
    ) -> Self {
        let geom = ConvGeom {
            c: f.cin,
            h,
            w,
            k: f.k,
            stride: f.stride,
            pad: f.pad,
        };
        let cols = if geom.is_pointwise() {
            Vec::new()
        } else {
            vec![0.0; geom.rows() * geom.ho() * geom.wo()]
        };
        Self {
            backend,
            geom,
            cout: f.cout,
            weight: weight.to_vec(),
            bias: bias.to_vec(),
            cols,
            phases: if f.cin == 3 {
                vec![0.0; 6 * h * w.div_ceil(2)]
            } else {
                Vec::new()
            },
            padded: Vec::new(),
        }
    }

    /// Output size.
    pub fn out_hw(&self) -> (usize, usize) {
        (self.geom.ho(), self.geom.wo())
    }

    /// Output values, `cout * ho * wo`.
    pub fn out_len(&self) -> usize {
        self.cout * self.geom.ho() * self.geom.wo()
    }

    /// `out = W x + bias` for one `[cin, h, w]` input.
    pub fn run(&mut self, x: &[f32], out: &mut [f32]) {
        let g = self.geom;
        assert_eq!(x.len(), g.c * g.h * g.w, "real conv input size");
        if g.is_pointwise() {
            self.product(x, out);
        } else {
            let mut cols = std::mem::take(&mut self.cols);
            im2col(x, &g, false, &mut cols);
            self.product(&cols, out);
            self.cols = cols;
        }
    }

    /// [`RealConv::run`] on an interleaved RGB u8 frame (3 input channels; `bytes_per_pixel`
    /// 3 for RGB, 4 for RGBA, whose alpha is skipped), normalising
    /// while building the im2col matrix: `lut[v]` must be
    /// [`normalize_value`](super::super::models::normalize_value)`(v)`, so the
    /// values, and the result, are those of `normalize_rgb` followed by `run`.
    pub fn run_rgb(
        &mut self,
        rgb: &[u8],
        bytes_per_pixel: usize,
        lut: &[f32; 256],
        out: &mut [f32],
    ) {
        let g = self.geom;
        let bpp = bytes_per_pixel;
        assert!(
            g.c == 3 && bpp >= 3 && rgb.len() == bpp * g.h * g.w,
            "real conv rgb input size"
        );
        assert!(!g.is_pointwise(), "run_rgb needs an im2col convolution");
        if self.backend == Backend::Direct && conv3x3_s2_available(&g) {
            self.run_rgb_direct(rgb, bpp, lut, out);
            return;
        }
        // Normalise into per-channel planes split by column parity: with stride 2 every tap
        // row of im2col is then a contiguous slice of one parity plane.
        let half = g.w.div_ceil(2);
        let mut phases = std::mem::take(&mut self.phases);
        phases.resize(3 * 2 * g.h * half, 0.0);
        for (y, src) in rgb.chunks_exact(bpp * g.w).enumerate() {
            // Plane (ci, parity), row y: contiguous runs of `half` values.
            for ci in 0..3 {
                for parity in 0..2 {
                    let start = ((ci * 2 + parity) * g.h + y) * half;
                    let dst = &mut phases[start..start + half];
                    let px = src.get(bpp * parity + ci..).unwrap_or(&[]);
                    let px = px.iter().step_by(2 * bpp);
                    for (d, &v) in dst.iter_mut().zip(px) {
                        *d = lut[usize::from(v)];
                    }
                }
            }
        }
        let (ho, wo) = (g.ho(), g.wo());
        let mut cols = std::mem::take(&mut self.cols);
        for ci in 0..3 {
            for ky in 0..g.k {
                for kx in 0..g.k {
                    let row = (ci * g.k + ky) * g.k + kx;
                    let dst = &mut cols[row * ho * wo..(row + 1) * ho * wo];
                    let (lo, hi) = valid_cols(&g, kx, wo);
                    for oy in 0..ho {
                        let iy = (oy * g.stride + ky) as isize - g.pad as isize;
                        let out_row = &mut dst[oy * wo..(oy + 1) * wo];
                        if iy < 0 || iy >= g.h as isize {
                            out_row.fill(0.0);
                            continue;
                        }
                        out_row[..lo].fill(0.0);
                        out_row[hi..].fill(0.0);
                        let first = lo * g.stride + kx - g.pad;
                        if g.stride == 2 {
                            let plane =
                                &phases[((ci * 2 + first % 2) * g.h + iy as usize) * half..];
                            let start = first / 2;
                            out_row[lo..hi].copy_from_slice(&plane[start..start + hi - lo]);
                        } else {
                            for (i, o) in out_row[lo..hi].iter_mut().enumerate() {
                                let x = first + i * g.stride;
                                *o = phases[((ci * 2 + x % 2) * g.h + iy as usize) * half + x / 2];
                            }
                        }
                    }
                }
            }
        }
        self.product(&cols, out);
        self.cols = cols;
        self.phases = phases;
    }

    /// [`RealConv::run_rgb`] for a 3x3 / 2 convolution with padding 1 without the im2col
    /// matrix: the normalised planes, split by column parity, get a zero border, so that
    /// every tap of an output row reads a contiguous run of one plane, and
    /// [`super::dense::conv3x3_s2`] multiplies straight from them. Same products, same
    /// order, same zeros where a tap falls outside the image: the same bits as the im2col
    /// path.
    fn run_rgb_direct(&mut self, rgb: &[u8], bpp: usize, lut: &[f32; 256], out: &mut [f32]) {
        let g = self.geom;
        let layout = PaddedPlanes::new(g.h, g.w);
        let mut padded = std::mem::take(&mut self.padded);
        // The border is never written, so zeroing once per size is enough.
        if padded.len() != layout.len() {
            padded.clear();
            padded.resize(layout.len(), 0.0);
        }
        for (y, src) in rgb.chunks_exact(bpp * g.w).enumerate() {
            // Whole groups of 16 RGBA pixels through AVX-512 gathers from `lut` where it
            // can; the rest one value at a time. Either way `lut[v]` lands in place.
            let done = if bpp == 4 {
                super::dense::normalize_rgba_row(src, lut, &mut padded, layout, y)
            } else {
                0
            };
            for ci in 0..3 {
                for parity in 0..2 {
                    let start = layout.start(ci, parity, y + 1) + 1 + done / 2;
                    let n = (g.w - done + 1 - parity) / 2;
                    let dst = &mut padded[start..start + n];
                    let px = src.get(bpp * (done + parity) + ci..).unwrap_or(&[]);
                    let px = px.iter().step_by(2 * bpp);
                    for (d, &v) in dst.iter_mut().zip(px) {
                        *d = lut[usize::from(v)];
                    }
                }
            }
        }
        let plane = g.ho() * g.wo();
        assert_eq!(out.len(), self.cout * plane, "real conv output size");
        super::dense::conv3x3_s2(
            &self.weight,
            &self.bias,
            &padded,
            layout,
            (g.ho(), g.wo()),
            out,
        );
        self.padded = padded;
    }

    fn product(&self, cols: &[f32], out: &mut [f32]) {
        let g = self.geom;
        let plane = g.ho() * g.wo();
        assert_eq!(out.len(), self.cout * plane, "real conv output size");
        match self.backend {
            Backend::Gemm => {
                matmul(
                    out,
                    self.cout,
                    plane,
                    g.rows(),
                    &self.weight,
                    false,
                    cols,
                    false,
                    false,
                );
                for (p, &b) in out.chunks_mut(plane).zip(&self.bias) {
                    p.iter_mut().for_each(|v| *v += b);
                }
            }
            Backend::Direct => dense(&self.weight, &self.bias, cols, plane, out),
        }
    }
}
