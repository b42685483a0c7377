//! The plain reference implementation of a folded Binary-SegNet.
//!
//! It walks the same topology as [`super::Engine`] with unpacked values: a binary
//! convolution is the textbook loop `acc = sum over in-image taps and channels of
//! sign(x) sign(w)` in `i32` (Binary-SegNet Eq. 4), followed by [`affine`] or [`sign_bit`];
//! a binary output is materialised as +1.0 / -1.0. Real-valued layers (stem, head, the
//! twin's convolutions), pooling, resizing and tanh are the same functions the engine
//! uses, in the engine's order (stem conv, max pool, then tanh). The engine must match it
//! bit for bit on every kernel path
//! (`tests/segnet_engine.rs`). It allocates freely: it is for tests, not for the loop.

use super::super::error::Result;
use super::super::layers::Bilinear;
use super::super::layers::act::tanh_in_place;
use super::super::layers::resample::{adaptive_avg_pool_image, maxpool2_image};
use super::super::models::normalize_rgb;
use super::bits::{affine, sign_bit};
use super::check_frame;
use super::fold::{FoldedConv, FoldedKind, FoldedNet};
use super::real::{Backend, RealConv};

/// A `[c, h, w]` map.
struct Map {
    c: usize,
    h: usize,
    w: usize,
    v: Vec<f32>,
}

/// Integer dot products of a binary convolution, `[cout, ho, wo]`.
fn binary_acc(f: &FoldedConv, signs: &[i8], x: &Map) -> (Vec<i32>, usize, usize) {
    let (ho, wo) = f.out_hw(x.h, x.w);
    let mut acc = vec![0i32; f.cout * ho * wo];
    for co in 0..f.cout {
        for oy in 0..ho {
            for ox in 0..wo {
                let mut s = 0i32;
                for ci in 0..f.cin {
                    for ky in 0..f.k {
                        let iy = (oy * f.stride + ky) as isize - f.pad as isize;
                        for kx in 0..f.k {
                            let ix = (ox * f.stride + kx) as isize - f.pad as isize;
                            if iy < 0 || ix < 0 || iy >= x.h as isize || ix >= x.w as isize {
                                continue;
                            }
                            let v = x.v[(ci * x.h + iy as usize) * x.w + ix as usize];
                            let a = if v >= 0.0 { 1 } else { -1 };
                            let w = i32::from(signs[((co * f.cin + ci) * f.k + ky) * f.k + kx]);
                            s += a * w;
                        }
                    }
                }
                acc[(co * ho + oy) * wo + ox] = s;
            }
        }
    }
    (acc, ho, wo)
}

/// Runs one convolution; `as_sign` asks for +-1 outputs (binary convs only).
fn conv(f: &FoldedConv, x: &Map, as_sign: bool, backend: Backend) -> Map {
    match &f.kind {
        FoldedKind::Binary { signs, scale, bias } => {
            let (acc, ho, wo) = binary_acc(f, signs, x);
            let plane = ho * wo;
            let v = acc
                .iter()
                .enumerate()
                .map(|(i, &a)| {
                    let c = i / plane;
                    if as_sign {
                        if sign_bit(a, scale[c], bias[c]) {
                            1.0
                        } else {
                            -1.0
                        }
                    } else {
                        affine(a, scale[c], bias[c])
                    }
                })
                .collect();
            Map {
                c: f.cout,
                h: ho,
                w: wo,
                v,
            }
        }
        FoldedKind::Real { weight, bias } => {
            let mut rc = RealConv::from_parts(f, weight, bias, x.h, x.w, backend);
            let (ho, wo) = rc.out_hw();
            let mut v = vec![0.0; rc.out_len()];
            rc.run(&x.v, &mut v);
            Map {
                c: f.cout,
                h: ho,
                w: wo,
                v,
            }
        }
    }
}

fn tanh(mut m: Map) -> Map {
    tanh_in_place(&mut m.v);
    m
}

/// The reference's output for one frame: the logit difference (class 1 - class 0) at
/// input resolution; the mask is `diff > 0`.
pub fn reference_logit_diff(
    net: &FoldedNet,
    rgb: &[u8],
    width: u32,
    height: u32,
) -> Result<Vec<f32>> {
    check_frame(rgb, width, height)?;
    let (w, h) = (width as usize, height as usize);
    let mut input = Map {
        c: 3,
        h,
        w,
        v: vec![0.0; 3 * w * h],
    };
    normalize_rgb(rgb, w, h, &mut input.v);

    let s = conv(&net.stem, &input, false, Backend::Direct);
    let mut pooled = vec![0.0; s.c * (s.h / 2) * (s.w / 2)];
    maxpool2_image(&s.v, s.c, s.h, s.w, &mut pooled);
    let mut x = tanh(Map {
        c: s.c,
        h: s.h / 2,
        w: s.w / 2,
        v: pooled,
    });

    for b in &net.blocks {
        // A binary conv1 feeds only a sign: its tanh folds away (sign(tanh z) = sign z).
        let h1 = if b.conv1.is_binary() {
            conv(&b.conv1, &x, true, Backend::Gemm)
        } else {
            tanh(conv(&b.conv1, &x, false, Backend::Gemm))
        };
        let mut y = conv(&b.conv2, &h1, false, Backend::Gemm);
        let sc = match &b.down {
            Some(d) => conv(d, &x, false, Backend::Gemm).v,
            None => x.v.clone(),
        };
        for (a, s) in y.v.iter_mut().zip(&sc) {
            *a += s;
        }
        x = y;
    }

    let plane = x.h * x.w;
    let mut cat = x.v.clone();
    let mut cat_c = x.c;
    for (bins, f) in &net.psp {
        let mut p = Map {
            c: x.c,
            h: *bins,
            w: *bins,
            v: vec![0.0; x.c * bins * bins],
        };
        adaptive_avg_pool_image(&x.v, x.c, x.h, x.w, *bins, &mut p.v);
        let y = tanh(conv(f, &p, false, Backend::Gemm));
        let up = Bilinear::new(y.h, y.w, x.h, x.w);
        let mut out = vec![0.0; y.c * plane];
        for (src, dst) in y.v.chunks(y.h * y.w).zip(out.chunks_mut(plane)) {
            up.plane(src, dst);
        }
        cat.extend_from_slice(&out);
        cat_c += y.c;
    }
    let cat = Map {
        c: cat_c,
        h: x.h,
        w: x.w,
        v: cat,
    };
    let fused = tanh(conv(&net.fuse, &cat, false, Backend::Gemm));
    let logits = conv(&net.head, &fused, false, Backend::Direct);
    let diff: Vec<f32> = (0..plane)
        .map(|i| logits.v[plane + i] - logits.v[i])
        .collect();
    let up = Bilinear::new(x.h, x.w, h, w);
    let mut out = vec![0.0; w * h];
    up.plane(&diff, &mut out);
    Ok(out)
}
