//! The exact Euclidean distance transform (Felzenszwalb and Huttenlocher 2012).

use super::*;

/// Scratch buffers of the distance transform, kept between updates.
#[derive(Clone, Debug, Default)]
pub struct EdtScratch {
    f: Vec<f64>,
    d: Vec<f64>,
    v: Vec<usize>,
    z: Vec<f64>,
}

/// Squared distance standing for "no obstacle on this line" (finite, so the parabola
/// intersections below never compute `inf - inf`).
const FAR_CELLS2: f64 = 1e20;

impl EdtScratch {
    /// One-dimensional squared distance transform of `f[..n]` into `d[..n]`: the lower
    /// envelope of parabolas (Felzenszwalb and Huttenlocher 2012, Algorithm 1).
    fn transform_1d(&mut self, n: usize) {
        let Self { f, d, v, z } = self;
        d.resize(n, 0.0);
        v.resize(n, 0);
        z.resize(n + 1, 0.0);
        let mut k = 0;
        v[0] = 0;
        z[0] = f64::NEG_INFINITY;
        z[1] = f64::INFINITY;
        let sq = |q: usize| (q * q) as f64;
        for q in 1..n {
            loop {
                let p = v[k];
                let s = ((f[q] + sq(q)) - (f[p] + sq(p))) / (2.0 * (q - p) as f64);
                if k > 0 && s <= z[k] {
                    k -= 1;
                    continue;
                }
                k += 1;
                v[k] = q;
                z[k] = s;
                z[k + 1] = f64::INFINITY;
                break;
            }
        }
        k = 0;
        for (q, dq) in d.iter_mut().enumerate().take(n) {
            while z[k + 1] < q as f64 {
                k += 1;
            }
            let p = v[k];
            *dq = sq(q.abs_diff(p)) + f[p];
        }
    }
}

/// Exact Euclidean distance transform: for each cell (row-major) the distance from its
/// centre to the nearest cell where `occupied(index)` holds, metres, written into `out`
/// (`f64::INFINITY` when no cell is occupied). Two separable passes of the 1D transform
/// (Felzenszwalb and Huttenlocher 2012); no allocation once `out` and `scratch` have grown.
pub fn distance_transform_into(
    geometry: &GridGeometry,
    occupied: impl Fn(usize) -> bool,
    out: &mut Vec<f64>,
    scratch: &mut EdtScratch,
) {
    let (w, h) = (geometry.width, geometry.height);
    out.clear();
    out.resize(w * h, 0.0);
    for row in 0..h {
        scratch.f.clear();
        scratch.f.extend((0..w).map(|x| {
            if occupied(row * w + x) {
                0.0
            } else {
                FAR_CELLS2
            }
        }));
        scratch.transform_1d(w);
        out[row * w..(row + 1) * w].copy_from_slice(&scratch.d[..w]);
    }
    for col in 0..w {
        scratch.f.clear();
        scratch.f.extend((0..h).map(|y| out[y * w + col]));
        scratch.transform_1d(h);
        for y in 0..h {
            out[y * w + col] = scratch.d[y];
        }
    }
    for d2 in out.iter_mut() {
        *d2 = if *d2 >= 0.5 * FAR_CELLS2 {
            f64::INFINITY
        } else {
            d2.sqrt() * geometry.resolution_m
        };
    }
}
