//! 3x3 depthwise convolution (one filter per channel), as in MobileNetV2's inverted
//! residual blocks (IRDC-Net, Section 3.1). Real-valued only; direct loops (the layer has
//! 9 multiply-adds per output value, too few for GEMM to pay).
//!
//! Input `[n, c, h, w]`, output `[n, c, ho, wo]`, stride 1 or 2, `ho = (h - 1) / stride + 1`.
//! With dilation `d` ([`DepthwiseConv2d::with_dilation`]: DeepLab's atrous MobileNetV2
//! stages, which trade a stride for a dilation) the taps are `d` apart and the padding is
//! `d`, so the output size does not change; `d = 1` is the plain layer, same bits.

use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use super::super::param::{ParamId, ParamStore, kaiming_uniform};
use super::super::tensor::Tensor;
use super::conv::ConvGeom;

/// A depthwise 3x3 convolution layer without bias (batch norm follows).
#[derive(Clone, Debug)]
pub struct DepthwiseConv2d {
    /// Channels (in = out).
    pub c: usize,
    /// Stride (1 or 2).
    pub stride: usize,
    /// Spacing of the taps, and the padding (1: a plain 3x3).
    pub dilation: usize,
    /// Weight `[c, 1, 3, 3]`.
    pub weight: ParamId,
    input: Tensor,
}

impl DepthwiseConv2d {
    /// A new layer with Kaiming-uniform weights (fan-in 9).
    pub fn new(
        ps: &mut ParamStore,
        rng: &mut ChaCha8Rng,
        name: &str,
        c: usize,
        stride: usize,
    ) -> Self {
        let weight = ps.add(
            format!("{name}.weight"),
            vec![c, 1, 3, 3],
            kaiming_uniform(rng, c * 9, 9),
        );
        Self {
            c,
            stride,
            dilation: 1,
            weight,
            input: Tensor::default(),
        }
    }

    /// The same layer with its taps `d` apart and padding `d` (`d = 0` is taken as 1).
    pub fn with_dilation(mut self, d: usize) -> Self {
        self.dilation = d.max(1);
        self
    }

    /// The geometry for an input of `h x w` (its `ho()`/`wo()` are the output size at any
    /// dilation: the padding grows with the taps' spacing).
    fn geom(&self, h: usize, w: usize) -> ConvGeom {
        ConvGeom {
            c: self.c,
            h,
            w,
            k: 3,
            stride: self.stride,
            pad: 1,
        }
    }

    /// Forward pass; caches the input when `train`.
    pub fn forward(&mut self, ps: &ParamStore, x: &Tensor, train: bool) -> Tensor {
        let g = self.geom(x.h, x.w);
        let (ho, wo) = (g.ho(), g.wo());
        let wt = ps.data(self.weight);
        let mut out = Tensor::zeros(x.n, x.c, ho, wo);
        let plane_in = x.plane();
        let d = self.dilation;
        out.data
            .par_chunks_mut(ho * wo)
            .zip(x.data.par_chunks(plane_in))
            .enumerate()
            .for_each(|(i, (o, xi))| {
                let k = &wt[(i % g.c) * 9..(i % g.c) * 9 + 9];
                for oy in 0..ho {
                    for ox in 0..wo {
                        let mut s = 0.0;
                        for ky in 0..3 {
                            let iy = (oy * g.stride + ky * d) as isize - d as isize;
                            if iy < 0 || iy >= g.h as isize {
                                continue;
                            }
                            for kx in 0..3 {
                                let ix = (ox * g.stride + kx * d) as isize - d as isize;
                                if ix >= 0 && ix < g.w as isize {
                                    s += k[ky * 3 + kx] * xi[iy as usize * g.w + ix as usize];
                                }
                            }
                        }
                        o[oy * wo + ox] = s;
                    }
                }
            });
        if train {
            self.input = x.clone();
        }
        out
    }

    /// Backward pass: adds the weight gradient, returns the input gradient.
    pub fn backward(&mut self, ps: &mut ParamStore, dy: &Tensor) -> Tensor {
        let x = &self.input;
        let g = self.geom(x.h, x.w);
        let (ho, wo) = (g.ho(), g.wo());
        let wt = ps.data(self.weight).to_vec();
        let mut dx = x.zeros_like();
        let dil = self.dilation;
        let partial: Vec<[f32; 9]> = dx
            .data
            .par_chunks_mut(x.plane())
            .zip(x.data.par_chunks(x.plane()))
            .zip(dy.data.par_chunks(ho * wo))
            .enumerate()
            .map(|(i, ((dxi, xi), dyi))| {
                let k = &wt[(i % g.c) * 9..(i % g.c) * 9 + 9];
                let mut dk = [0.0f32; 9];
                for oy in 0..ho {
                    for ox in 0..wo {
                        let dv = dyi[oy * wo + ox];
                        for ky in 0..3 {
                            let iy = (oy * g.stride + ky * dil) as isize - dil as isize;
                            if iy < 0 || iy >= g.h as isize {
                                continue;
                            }
                            for kx in 0..3 {
                                let ix = (ox * g.stride + kx * dil) as isize - dil as isize;
                                if ix >= 0 && ix < g.w as isize {
                                    let j = iy as usize * g.w + ix as usize;
                                    dk[ky * 3 + kx] += dv * xi[j];
                                    dxi[j] += dv * k[ky * 3 + kx];
                                }
                            }
                        }
                    }
                }
                dk
            })
            .collect();
        let p = ps.get_mut(self.weight);
        for (i, dk) in partial.iter().enumerate() {
            let c = i % g.c;
            for (a, b) in p.grad[c * 9..c * 9 + 9].iter_mut().zip(dk) {
                *a += b;
            }
        }
        dx
    }
}
