//! Binary morphology: dilate, erode, close, open with a square or disc element.
//!
//! Input: a [`Mask`]. Output: a [`Mask`] of the same size, written into a caller-owned
//! buffer. The indoor-navigation seed (section 3.3) closes the predicted floor mask to "connect
//! disjoint pixels within the predicted patches"; [`Morphology::close`] does that.
//!
//! Cost grows at most linearly with the radius, never with the element area:
//! - a square of radius r (side 2r+1) is separable: a running count of positive pixels in a
//!   (2r+1)-wide window along each row, then the same along each column;
//! - a disc of radius r ({(dx, dy) : dx^2 + dy^2 <= r^2}) first gets, per pixel, the
//!   distance to the nearest positive pixel in its column (two sweeps, capped at r + 1).
//!   Then, per row, either the exact squared Euclidean distance transform of Felzenszwalb
//!   and Huttenlocher (2012), thresholded at r^2 (O(pixels) for any radius; used from
//!   radius 8), or, for small discs, one vectorised sweep per column offset dx checking
//!   "vertical distance <= floor(sqrt(r^2 - dx^2))" (O(pixels * r), faster below radius 8).
//!
//! Elements up to [`BIT_MAX_RADIUS`] (every radius a scenario may set) run on bit-packed
//! rows instead, 64 pixels per word: widening a row by one pixel is two shifts and two ORs
//! per word, and the element is the OR, over its rows dy, of the source row y + dy widened
//! by that row's half-width (r for the square, floor(sqrt(r^2 - dy^2)) for the disc).
//! Closing and opening pack once and unpack once. The byte paths above stay for larger
//! radii, and the tests check both against the textbook definition.
//!
//! Borders: dilation treats pixels outside the image as 0 and erosion treats them as 1
//! (OpenCV's defaults), so closing never removes a pixel and opening never adds one. Erosion
//! is computed as the dual of dilation (both elements are symmetric): a pixel survives
//! erosion iff no 0 pixel lies under the element.

use serde::{Deserialize, Serialize};

use crate::error::Result;
use crate::mask::Mask;
use bits::complement_rows;

mod bits;

/// Discs from this radius up use the O(pixels) parabola-envelope row pass; smaller ones
/// the per-offset sweep, which is faster there (see `benches/geometry.rs`).
const ENVELOPE_MIN_RADIUS: u32 = 8;

/// Elements up to this radius take the bit-packed path (cost O(pixels / 64 * radius)).
pub const BIT_MAX_RADIUS: u32 = 64;

/// The neighbourhood a morphological operation looks at.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum StructuringElement {
    /// The (2r+1) x (2r+1) square of Chebyshev radius `radius` pixels.
    Square {
        /// Half-side in pixels; 0 is the identity.
        radius: u32,
    },
    /// All offsets with dx^2 + dy^2 <= radius^2.
    Disc {
        /// Radius in pixels; 0 is the identity. 2-4 px closes segmentation speckle.
        radius: u32,
    },
}

/// Reusable scratch buffers for morphology; create once and keep it across frames, then no
/// call allocates once sizes are stable.
#[derive(Clone, Debug, Default)]
pub struct Morphology {
    /// The intermediate mask of close/open.
    between: Mask,
    /// Row-pass result of the separable square (one byte per pixel).
    rows: Vec<u8>,
    /// Per-column running counts (square) or distances (disc) of the vertical pass.
    column_counts: Vec<u32>,
    /// Column-pass distances of the distance transform, capped at r + 1 (one per pixel).
    vertical: Vec<u32>,
    /// One row of squared column distances.
    row_f: Vec<f64>,
    /// Lower-envelope parabola vertices of one row.
    vertices: Vec<usize>,
    /// Lower-envelope boundaries of one row.
    bounds: Vec<f64>,
    /// Bit-packed path: the source plane, the plane being widened, a spare, the result.
    bits_src: Vec<u64>,
    bits_wide: Vec<u64>,
    bits_spare: Vec<u64>,
    bits_out: Vec<u64>,
}

impl Morphology {
    /// Empty scratch space; the first call sizes it.
    pub fn new() -> Self {
        Self::default()
    }

    /// `dst` = `src` dilated by `element` (positive wherever the element, centred there,
    /// touches a positive pixel).
    pub fn dilate(
        &mut self,
        src: &Mask,
        element: StructuringElement,
        dst: &mut Mask,
    ) -> Result<()> {
        self.spread(src, element, 1, dst)
    }

    /// `dst` = `src` eroded by `element` (positive wherever the element, centred there, lies
    /// wholly on positive pixels or outside the image).
    pub fn erode(&mut self, src: &Mask, element: StructuringElement, dst: &mut Mask) -> Result<()> {
        self.spread(src, element, 0, dst)
    }

    /// `dst` = closing of `src` (dilate, then erode): fills holes and gaps smaller than the
    /// element without moving straight boundaries.
    pub fn close(&mut self, src: &Mask, element: StructuringElement, dst: &mut Mask) -> Result<()> {
        self.two_pass(src, element, 1, dst)
    }

    /// `dst` = opening of `src` (erode, then dilate): removes specks smaller than the element.
    pub fn open(&mut self, src: &Mask, element: StructuringElement, dst: &mut Mask) -> Result<()> {
        self.two_pass(src, element, 0, dst)
    }

    /// Closes `mask` in place.
    pub fn close_in_place(&mut self, mask: &mut Mask, element: StructuringElement) -> Result<()> {
        self.two_pass_in_place(mask, element, 1)
    }

    /// Opens `mask` in place.
    pub fn open_in_place(&mut self, mask: &mut Mask, element: StructuringElement) -> Result<()> {
        self.two_pass_in_place(mask, element, 0)
    }

    /// `dst` = `spread(spread(src, first), 1 - first)`: closing for `first` = 1, opening for
    /// 0, through the reusable intermediate buffer.
    fn two_pass(
        &mut self,
        src: &Mask,
        element: StructuringElement,
        first: u8,
        dst: &mut Mask,
    ) -> Result<()> {
        if bit_path(element) {
            self.two_pass_bits(src, element, first)?;
            dst.resize(src.width, src.height);
            self.unpack(first == 1, dst);
            return Ok(());
        }
        let mut between = std::mem::take(&mut self.between);
        let result = self
            .spread(src, element, first, &mut between)
            .and_then(|()| self.spread(&between, element, 1 - first, dst));
        self.between = between;
        result
    }

    /// The bit path of [`Self::two_pass`]: `bits_out` = the result, complemented for a
    /// closing (`first` = 1). Dilation of the positives (closing) or of the complement
    /// (opening), then of the result's complement (the other operation's dual).
    fn two_pass_bits(&mut self, src: &Mask, element: StructuringElement, first: u8) -> Result<()> {
        src.check_size()?;
        self.pack(src, first == 0);
        self.dilate_bits(src.width, src.height, element);
        std::mem::swap(&mut self.bits_src, &mut self.bits_out);
        complement_rows(&mut self.bits_src, src.width as usize);
        self.dilate_bits(src.width, src.height, element);
        Ok(())
    }

    /// [`Self::two_pass`] with `mask` as both source and destination.
    fn two_pass_in_place(
        &mut self,
        mask: &mut Mask,
        element: StructuringElement,
        first: u8,
    ) -> Result<()> {
        if bit_path(element) {
            // The mask is read whole into bits before it is written: no copy needed.
            self.two_pass_bits(mask, element, first)?;
            self.unpack(first == 1, mask);
            return Ok(());
        }
        let mut between = std::mem::take(&mut self.between);
        let result = self
            .spread(mask, element, first, &mut between)
            .and_then(|()| self.spread(&between, element, 1 - first, mask));
        self.between = between;
        result
    }

    /// Writes `target` to every pixel of `dst` whose element neighbourhood (clipped to the
    /// image) contains a `src` pixel of class `target`, and the other class elsewhere.
    /// `target` = 1 is dilation, `target` = 0 erosion.
    fn spread(
        &mut self,
        src: &Mask,
        element: StructuringElement,
        target: u8,
        dst: &mut Mask,
    ) -> Result<()> {
        src.check_size()?;
        dst.resize(src.width, src.height);
        if bit_path(element) {
            // Erosion is the dilation of the complement, complemented.
            let invert = target == 0;
            self.pack(src, invert);
            self.dilate_bits(src.width, src.height, element);
            self.unpack(invert, dst);
            return Ok(());
        }
        match element {
            StructuringElement::Square { radius } => self.spread_square(src, radius, target, dst),
            StructuringElement::Disc { radius } => self.spread_disc(src, radius, target, dst),
        }
        Ok(())
    }

    fn spread_square(&mut self, src: &Mask, radius: u32, target: u8, dst: &mut Mask) {
        let (w, h) = (src.width as usize, src.height as usize);
        let r = radius as usize;
        let is_target = |b: u8| u32::from((b != 0) == (target != 0));
        // Row pass: rows[i] = 1 iff a target pixel lies within r along the row.
        self.rows.resize(w * h, 0);
        for y in 0..h {
            let row = &src.data[y * w..(y + 1) * w];
            let out = &mut self.rows[y * w..(y + 1) * w];
            let mut count: u32 = row[..r.min(w)].iter().map(|&b| is_target(b)).sum();
            for x in 0..w {
                if x + r < w {
                    count += is_target(row[x + r]);
                }
                if x > r {
                    count -= is_target(row[x - r - 1]);
                }
                out[x] = u8::from(count > 0);
            }
        }
        // Column pass over the row result, one running count per column, row-major.
        self.column_counts.clear();
        self.column_counts.resize(w, 0);
        for y in 0..r.min(h) {
            for (c, &b) in self.column_counts.iter_mut().zip(&self.rows[y * w..]) {
                *c += u32::from(b);
            }
        }
        let (hit, miss) = (u8::from(target != 0), u8::from(target == 0));
        for y in 0..h {
            if y + r < h {
                let add = &self.rows[(y + r) * w..(y + r + 1) * w];
                for (c, &b) in self.column_counts.iter_mut().zip(add) {
                    *c += u32::from(b);
                }
            }
            if y > r {
                let sub = &self.rows[(y - r - 1) * w..(y - r) * w];
                for (c, &b) in self.column_counts.iter_mut().zip(sub) {
                    *c -= u32::from(b);
                }
            }
            let out = &mut dst.data[y * w..(y + 1) * w];
            for (o, &c) in out.iter_mut().zip(&self.column_counts) {
                *o = if c > 0 { hit } else { miss };
            }
        }
    }

    fn spread_disc(&mut self, src: &Mask, radius: u32, target: u8, dst: &mut Mask) {
        let (w, h) = (src.width as usize, src.height as usize);
        let flip = u8::from(target == 0);
        // Distances beyond the radius only need to stay beyond it, so the column pass caps
        // them at r + 1: with f capped at C > r^2 the transform becomes min(d^2, C), which
        // thresholds identically, and every value stays a small exact integer.
        let cap = radius.saturating_add(1);
        // Column pass, row-major: distance to the nearest target pixel in the same column,
        // swept down then up with one running counter per column.
        self.vertical.clear();
        self.vertical.resize(w * h, cap);
        self.column_counts.clear();
        self.column_counts.resize(w, cap);
        for y in 0..h {
            let row = &src.data[y * w..(y + 1) * w];
            let out = &mut self.vertical[y * w..(y + 1) * w];
            for ((run, &b), o) in self.column_counts.iter_mut().zip(row).zip(out) {
                *run = if (u8::from(b != 0) ^ flip) != 0 {
                    0
                } else {
                    run.saturating_add(1).min(cap)
                };
                *o = *run;
            }
        }
        self.column_counts.fill(cap);
        for y in (0..h).rev() {
            let row = &src.data[y * w..(y + 1) * w];
            let out = &mut self.vertical[y * w..(y + 1) * w];
            for ((run, &b), o) in self.column_counts.iter_mut().zip(row).zip(out) {
                *run = if (u8::from(b != 0) ^ flip) != 0 {
                    0
                } else {
                    run.saturating_add(1).min(cap)
                };
                *o = (*o).min(*run);
            }
        }
        if radius < ENVELOPE_MIN_RADIUS {
            self.disc_rows_by_offsets(w, h, radius, target, dst);
        } else {
            self.disc_rows_by_envelope(w, h, radius, target, dst);
        }
    }

    /// Row pass for small discs: pixel x is hit iff some column x + dx, |dx| <= r, has a
    /// target within vertical distance floor(sqrt(r^2 - dx^2)). O(pixels * (2r + 1)) but
    /// each offset is one branch-free sweep the compiler vectorises.
    fn disc_rows_by_offsets(
        &mut self,
        w: usize,
        h: usize,
        radius: u32,
        target: u8,
        dst: &mut Mask,
    ) {
        let r = radius as usize;
        let flip = u8::from(target == 0);
        for y in 0..h {
            let column = &self.vertical[y * w..(y + 1) * w];
            let out = &mut dst.data[y * w..(y + 1) * w];
            out.fill(0);
            // Offsets wider than the row overlap nothing.
            let reach_x = r.min(w.saturating_sub(1)) as isize;
            for dx in -reach_x..=reach_x {
                let reach = isqrt(radius * radius - (dx * dx) as u32);
                let (lo, hi) = ((-dx).max(0) as usize, (w as isize - dx.max(0)) as usize);
                let src = &column[(lo as isize + dx) as usize..(hi as isize + dx) as usize];
                for (o, &d) in out[lo..hi].iter_mut().zip(src) {
                    *o |= u8::from(d <= reach);
                }
            }
            for o in out.iter_mut() {
                *o ^= flip;
            }
        }
    }

    /// Row pass for large discs: lower envelope of the parabolas (x - q)^2 + f(q), one row
    /// at a time (Felzenszwalb and Huttenlocher, Alg. 1), thresholded at r^2. O(pixels).
    fn disc_rows_by_envelope(
        &mut self,
        w: usize,
        h: usize,
        radius: u32,
        target: u8,
        dst: &mut Mask,
    ) {
        let cap = radius.saturating_add(1);
        let r_sq = f64::from(radius).powi(2);
        let (hit, miss) = (u8::from(target != 0), u8::from(target == 0));
        self.row_f.resize(w, 0.0);
        self.vertices.resize(w, 0);
        self.bounds.resize(w + 1, 0.0);
        for y in 0..h {
            let out = &mut dst.data[y * w..(y + 1) * w];
            let column = &self.vertical[y * w..(y + 1) * w];
            if column.iter().all(|&d| d >= cap) {
                out.fill(miss);
                continue;
            }
            let f = &mut self.row_f;
            for (fq, &d) in f.iter_mut().zip(column) {
                *fq = f64::from(d) * f64::from(d);
            }
            let (v, z) = (&mut self.vertices, &mut self.bounds);
            let mut k = 0usize;
            v[0] = 0;
            z[0] = f64::NEG_INFINITY;
            z[1] = f64::INFINITY;
            for q in 1..w {
                let qf = q as f64;
                // z[0] = -inf and s is finite, so k never underflows.
                let mut s;
                loop {
                    let p = v[k] as f64;
                    s = ((f[q] + qf * qf) - (f[v[k]] + p * p)) / (2.0 * (qf - p));
                    if s > z[k] {
                        break;
                    }
                    k -= 1;
                }
                k += 1;
                v[k] = q;
                z[k] = s;
                z[k + 1] = f64::INFINITY;
            }
            let mut k = 0usize;
            for (x, o) in out.iter_mut().enumerate() {
                let xf = x as f64;
                while z[k + 1] < xf {
                    k += 1;
                }
                let d = (xf - v[k] as f64).powi(2) + f[v[k]];
                *o = if d <= r_sq { hit } else { miss };
            }
        }
    }
}

/// Whether `element` takes the bit-packed path.
fn bit_path(element: StructuringElement) -> bool {
    match element {
        StructuringElement::Square { radius } | StructuringElement::Disc { radius } => {
            radius <= BIT_MAX_RADIUS
        }
    }
}

/// floor(sqrt(n)), exact for all u32.
fn isqrt(n: u32) -> u32 {
    let mut r = f64::from(n).sqrt() as u32;
    while r * r > n {
        r -= 1;
    }
    while (r + 1) * (r + 1) <= n {
        r += 1;
    }
    r
}

#[cfg(test)]
mod tests;
