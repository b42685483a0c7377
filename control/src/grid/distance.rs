//! The exact Euclidean distance transform (Felzenszwalb and Huttenlocher 2012), in full
//! ([`distance_transform_into`]) and kept up to date across occupancy changes
//! ([`IncrementalEdt`]).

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

/// Squared row-pass distance (cells^2) to a metric distance, metres.
fn metric(d2: f64, resolution_m: f64) -> f64 {
    if d2 >= 0.5 * FAR_CELLS2 {
        f64::INFINITY
    } else {
        d2.sqrt() * resolution_m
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
        *d2 = metric(*d2, geometry.resolution_m);
    }
}

/// The exact distance transform of a grid whose occupancy changes a little at a time,
/// optionally only out to a horizon.
///
/// The transform is separable: a row pass (each row's 1D transform depends on that row's
/// occupancy only), then a column pass over the row pass's output, where the squared
/// distance of cell `(x, y)` is the least `rows(x, r) + (y - r)^2` over the rows `r`. So
/// after an update only the rows whose occupancy changed go through the row pass again,
/// and only the columns in which that changed a row-pass value go through the column
/// pass. With a horizon `H` (cells), distances beyond it are reported as infinite, and a
/// changed row-pass value at row `r` that is (or was) within `H` can only change the
/// distances of rows `r - H ..= r + H`: only that stretch of the column is recomputed,
/// from the rows within `H` of it (which hold every minimiser of a distance within `H`).
/// An update after a frame that flipped a few cells then costs a pass over the occupancy
/// plus work proportional to the flipped cells times `H`, instead of the whole map.
///
/// Every pass that runs is the computation [`distance_transform_into`] does, on the same
/// row-pass values, and distances within the horizon are exact integers of cells^2 before
/// the square root whichever window produced them, so the output is bit-identical to a
/// full transform of the same occupancy with distances beyond the horizon set to
/// infinity (a test checks this on random updates). The first update, and any after the
/// geometry or the horizon changed, is a full transform. No allocation once the buffers
/// have grown.
#[derive(Clone, Debug, Default)]
pub struct IncrementalEdt {
    /// The geometry and horizon of the last update (`None` before the first).
    last: Option<(GridGeometry, Option<f64>)>,
    /// The occupancy the distances were computed from, row-major.
    occupied: Vec<bool>,
    /// Row-pass output: squared distance to the nearest obstacle in the same row, cells^2.
    rows_d2: Vec<f64>,
    /// Per column, the rows `lo..=hi` whose distances the last update recomputed (`lo >
    /// hi` where none).
    dirty: Vec<(usize, usize)>,
    scratch: EdtScratch,
}

impl IncrementalEdt {
    /// Brings `out` (metres, row-major, as [`distance_transform_into`] writes it) up to
    /// date with `occupied(index)`. Distances beyond `horizon_m` (when given) are set to
    /// infinity. `out` must hold the previous update's output: this value owns it between
    /// updates.
    pub fn update(
        &mut self,
        geometry: &GridGeometry,
        horizon_m: Option<f64>,
        occupied: impl Fn(usize) -> bool,
        out: &mut Vec<f64>,
    ) {
        let (w, h) = (geometry.width, geometry.height);
        // Squared horizon in cells^2, and its reach in rows.
        let horizon2 = horizon_m.map(|m| (m.max(0.0) / geometry.resolution_m).powi(2));
        // One row more than the horizon: a wider window is still exact, a narrower not.
        let reach = horizon2.map_or(h, |h2| (h2.sqrt().floor() as usize + 1).min(h));
        let full = self.last != Some((*geometry, horizon_m)) || out.len() != w * h;
        if full {
            self.last = Some((*geometry, horizon_m));
            self.occupied.clear();
            self.occupied.resize(w * h, false);
            self.rows_d2.clear();
            self.rows_d2.resize(w * h, 0.0);
            out.clear();
            out.resize(w * h, 0.0);
        }
        self.dirty.clear();
        self.dirty
            .resize(w, if full { (0, h - 1) } else { (usize::MAX, 0) });
        for row in 0..h {
            let cells = row * w..(row + 1) * w;
            let mut changed = full;
            for (i, was) in cells.clone().zip(&mut self.occupied[cells.clone()]) {
                let now = occupied(i);
                changed |= now != *was;
                *was = now;
            }
            if !changed {
                continue;
            }
            self.scratch.f.clear();
            self.scratch.f.extend(
                self.occupied[cells.clone()]
                    .iter()
                    .map(|&o| if o { 0.0 } else { FAR_CELLS2 }),
            );
            self.scratch.transform_1d(w);
            let rows = row.saturating_sub(reach)..=(row + reach).min(h - 1);
            for ((old, &new), dirty) in self.rows_d2[cells]
                .iter_mut()
                .zip(&self.scratch.d[..w])
                .zip(&mut self.dirty)
            {
                if *old == new {
                    continue;
                }
                if horizon2.is_none_or(|h2| old.min(new) <= h2) {
                    dirty.0 = dirty.0.min(*rows.start());
                    dirty.1 = dirty.1.max(*rows.end());
                }
                *old = new;
            }
        }
        for col in 0..w {
            let (lo, hi) = self.dirty[col];
            if lo > hi {
                continue;
            }
            // Every minimiser of a distance within the horizon lies within `reach` rows.
            let (from, to) = (lo.saturating_sub(reach), (hi + reach).min(h - 1));
            self.scratch.f.clear();
            self.scratch
                .f
                .extend((from..=to).map(|y| self.rows_d2[y * w + col]));
            self.scratch.transform_1d(to - from + 1);
            for y in lo..=hi {
                let d2 = self.scratch.d[y - from];
                out[y * w + col] = if horizon2.is_none_or(|h2| d2 <= h2) {
                    metric(d2, geometry.resolution_m)
                } else {
                    f64::INFINITY
                };
            }
        }
    }

    /// Per column, the rows `lo..=hi` whose distances the last update recomputed (every
    /// row after a full transform, `lo > hi` for an unchanged column); no other distance
    /// changed.
    pub fn changed_rows(&self) -> impl Iterator<Item = (usize, std::ops::RangeInclusive<usize>)> {
        self.dirty
            .iter()
            .enumerate()
            .filter(|(_, (lo, hi))| lo <= hi)
            .map(|(col, &(lo, hi))| (col, lo..=hi))
    }
}
