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
            src.check_size()?;
            // Dilation of the positives, then of the complement (erosion's dual).
            let invert = first == 0;
            self.pack(src, invert);
            self.dilate_bits(src.width, src.height, element);
            std::mem::swap(&mut self.bits_src, &mut self.bits_out);
            complement_rows(&mut self.bits_src, src.width as usize);
            self.dilate_bits(src.width, src.height, element);
            dst.resize(src.width, src.height);
            self.unpack(!invert, dst);
            return Ok(());
        }
        let mut between = std::mem::take(&mut self.between);
        let result = self
            .spread(src, element, first, &mut between)
            .and_then(|()| self.spread(&between, element, 1 - first, dst));
        self.between = between;
        result
    }

    /// [`Self::two_pass`] with `mask` as both source and destination.
    fn two_pass_in_place(
        &mut self,
        mask: &mut Mask,
        element: StructuringElement,
        first: u8,
    ) -> Result<()> {
        if bit_path(element) {
            let mut between = std::mem::take(&mut self.between);
            between.clone_from(mask);
            let result = self.two_pass(&between, element, first, mask);
            self.between = between;
            return result;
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

    /// Packs `src` (any nonzero byte is positive; complemented when `invert`) into
    /// `bits_src`, row by row, pixel x of a row at bit x % 64 of word x / 64; bits past the
    /// row's end stay 0.
    fn pack(&mut self, src: &Mask, invert: bool) {
        let w = src.width as usize;
        let words = w.div_ceil(64);
        self.bits_src.clear();
        if w == 0 {
            return;
        }
        self.bits_src.reserve(words * src.height as usize);
        for row in src.data.chunks_exact(w) {
            for chunk in row.chunks(64) {
                let mut word = 0u64;
                for (i, eight) in chunk.chunks(8).enumerate() {
                    let mut b = [0u8; 8];
                    b[..eight.len()].copy_from_slice(eight);
                    word |= pack8(u64::from_le_bytes(b)) << (8 * i);
                }
                if invert {
                    word = !word & low_bits(chunk.len());
                }
                self.bits_src.push(word);
            }
        }
    }

    /// Writes `bits_out` (complemented when `invert`) to `dst` as 0 / 1 bytes.
    fn unpack(&self, invert: bool, dst: &mut Mask) {
        let w = dst.width as usize;
        if w == 0 {
            return;
        }
        let flip = if invert { 0x0101_0101_0101_0101 } else { 0 };
        let words = w.div_ceil(64);
        for (row, bits) in dst
            .data
            .chunks_exact_mut(w)
            .zip(self.bits_out.chunks_exact(words))
        {
            for (chunk, &word) in row.chunks_mut(64).zip(bits) {
                for (i, eight) in chunk.chunks_mut(8).enumerate() {
                    let bytes =
                        (BYTES_OF_BITS[((word >> (8 * i)) & 0xff) as usize] ^ flip).to_le_bytes();
                    eight.copy_from_slice(&bytes[..eight.len()]);
                }
            }
        }
    }

    /// `bits_out` = `bits_src` dilated by `element` (see the module docs); `bits_src` is
    /// left as it was.
    fn dilate_bits(&mut self, width: u32, height: u32, element: StructuringElement) {
        let (w, h) = (width as usize, height as usize);
        let words = w.div_ceil(64);
        self.bits_out.clear();
        if w == 0 || h == 0 {
            return;
        }
        let (radius, disc) = match element {
            StructuringElement::Square { radius } => (radius, false),
            StructuringElement::Disc { radius } => (radius, true),
        };
        let half_width = |dy: u32| {
            if disc {
                isqrt(radius * radius - dy * dy)
            } else {
                radius
            }
        };
        self.bits_out.resize(words * h, 0);
        self.bits_wide.clone_from(&self.bits_src);
        // Rows beyond the image contribute nothing.
        let reach_y = radius.min(height.saturating_sub(1));
        for k in 0..=radius {
            for dy in 0..=reach_y {
                if half_width(dy) != k {
                    continue;
                }
                let d = dy as usize;
                // Row y takes source rows y - dy and y + dy.
                or_into(
                    &mut self.bits_out[d * words..],
                    &self.bits_wide[..(h - d) * words],
                );
                if d > 0 {
                    or_into(
                        &mut self.bits_out[..(h - d) * words],
                        &self.bits_wide[d * words..],
                    );
                }
            }
            if k == radius {
                break;
            }
            // Once the rows are as wide as the image, widening changes nothing.
            if k as usize >= w {
                continue;
            }
            self.bits_spare.resize(self.bits_wide.len(), 0);
            for (src, dst) in self
                .bits_wide
                .chunks_exact(words)
                .zip(self.bits_spare.chunks_exact_mut(words))
            {
                widen_row(src, dst, w);
            }
            std::mem::swap(&mut self.bits_wide, &mut self.bits_spare);
        }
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

/// The low `n` bits set (n <= 64).
fn low_bits(n: usize) -> u64 {
    if n >= 64 { u64::MAX } else { (1u64 << n) - 1 }
}

/// Eight bytes (little-endian in `x`) to eight bits, bit i set iff byte i is nonzero.
/// Each byte first becomes its top bit (set iff nonzero, with no carry between bytes),
/// moved to bit 0; the multiply then gathers byte i's bit into bit 56 + i, with no two
/// partial products overlapping.
fn pack8(x: u64) -> u64 {
    const LOW7: u64 = 0x7f7f_7f7f_7f7f_7f7f;
    const TOP: u64 = 0x8080_8080_8080_8080;
    let nonzero = (((x & LOW7) + LOW7) | x) & TOP;
    ((nonzero >> 7).wrapping_mul(0x0102_0408_1020_4080)) >> 56
}

/// Byte `b` to eight 0 / 1 bytes (little-endian), byte i = bit i of `b`.
const BYTES_OF_BITS: [u64; 256] = {
    let mut table = [0u64; 256];
    let mut b = 0;
    while b < 256 {
        let mut i = 0;
        while i < 8 {
            table[b] |= ((b as u64 >> i) & 1) << (8 * i);
            i += 1;
        }
        b += 1;
    }
    table
};

/// `dst |= src`, word by word.
fn or_into(dst: &mut [u64], src: &[u64]) {
    for (d, &s) in dst.iter_mut().zip(src) {
        *d |= s;
    }
}

/// One packed row widened by a pixel each way, clipped to `width` pixels.
fn widen_row(src: &[u64], dst: &mut [u64], width: usize) {
    let n = src.len();
    for i in 0..n {
        let from_left = if i > 0 { src[i - 1] >> 63 } else { 0 };
        let from_right = if i + 1 < n { src[i + 1] << 63 } else { 0 };
        dst[i] = src[i] | (src[i] << 1) | from_left | (src[i] >> 1) | from_right;
    }
    if let Some(last) = dst.last_mut() {
        *last &= low_bits(width - 64 * (n - 1));
    }
}

/// Complements every packed row of `bits` within `width` pixels.
fn complement_rows(bits: &mut [u64], width: usize) {
    let words = width.div_ceil(64);
    if words == 0 {
        return;
    }
    let tail = low_bits(width - 64 * (words - 1));
    for row in bits.chunks_exact_mut(words) {
        for w in row.iter_mut() {
            *w = !*w;
        }
        row[words - 1] &= tail;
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
mod tests {
    use super::*;

    /// splitmix64: a deterministic test stream without a dependency.
    fn rng(seed: &mut u64) -> u64 {
        *seed = seed.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = *seed;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    fn random_mask(w: u32, h: u32, percent: u64, seed: &mut u64) -> Mask {
        Mask::from_fn(w, h, |_, _| rng(seed) % 100 < percent)
    }

    fn offsets(element: StructuringElement) -> Vec<(i64, i64)> {
        let (r, disc) = match element {
            StructuringElement::Square { radius } => (i64::from(radius), false),
            StructuringElement::Disc { radius } => (i64::from(radius), true),
        };
        let mut out = Vec::new();
        for dy in -r..=r {
            for dx in -r..=r {
                if !disc || dx * dx + dy * dy <= r * r {
                    out.push((dx, dy));
                }
            }
        }
        out
    }

    /// The textbook definition, O(pixels * element size), with the documented borders.
    fn brute(src: &Mask, element: StructuringElement, dilate: bool) -> Mask {
        let offs = offsets(element);
        Mask::from_fn(src.width, src.height, |x, y| {
            let inside = offs.iter().filter_map(|&(dx, dy)| {
                let (nx, ny) = (i64::from(x) + dx, i64::from(y) + dy);
                let ok = nx >= 0 && ny >= 0 && nx < src.width.into() && ny < src.height.into();
                ok.then(|| src.get(nx as u32, ny as u32))
            });
            let mut inside = inside;
            if dilate {
                inside.any(|b| b)
            } else {
                inside.all(|b| b)
            }
        })
    }

    #[test]
    fn dilate_and_erode_match_brute_force_on_random_masks() {
        let mut seed = 7;
        let mut morph = Morphology::new();
        let mut out = Mask::default();
        for trial in 0..60u32 {
            let (w, h) = (1 + trial % 23, 1 + (trial * 7) % 19);
            let density = [5, 30, 50, 70, 95][trial as usize % 5];
            let src = random_mask(w, h, density, &mut seed);
            // Radii from 8 take the envelope row pass; 13 exceeds the largest mask side.
            for radius in [0, 1, 2, 3, 4, 7, 8, 9, 13] {
                for element in [
                    StructuringElement::Square { radius },
                    StructuringElement::Disc { radius },
                ] {
                    morph.dilate(&src, element, &mut out).expect("sized");
                    assert_eq!(
                        out,
                        brute(&src, element, true),
                        "dilate {element:?} {w}x{h}"
                    );
                    morph.erode(&src, element, &mut out).expect("sized");
                    assert_eq!(
                        out,
                        brute(&src, element, false),
                        "erode {element:?} {w}x{h}"
                    );
                }
            }
        }
    }

    #[test]
    fn pack8_gathers_the_nonzero_bytes() {
        let mut seed = 3;
        for _ in 0..1000 {
            let bytes = rng(&mut seed)
                .to_le_bytes()
                .map(|b| if b % 3 == 0 { 0 } else { b });
            let want = bytes
                .iter()
                .enumerate()
                .fold(0u64, |acc, (i, &b)| acc | (u64::from(b != 0) << i));
            assert_eq!(pack8(u64::from_le_bytes(bytes)), want, "{bytes:?}");
        }
    }

    /// The bit-packed path on rows of one to four words, against the textbook definition
    /// and against the byte paths it replaces.
    #[test]
    fn bit_path_matches_brute_force_and_the_byte_paths_on_wide_masks() {
        let mut seed = 5;
        let mut morph = Morphology::new();
        let (mut out, mut bytes) = (Mask::default(), Mask::default());
        for trial in 0..24u32 {
            let (w, h) = (
                [63, 64, 65, 127, 160, 200][trial as usize % 6],
                3 + trial % 11,
            );
            let src = random_mask(w, h, [10, 50, 90][trial as usize % 3], &mut seed);
            for radius in [0, 1, 2, 3, 5, 9, 40] {
                for element in [
                    StructuringElement::Square { radius },
                    StructuringElement::Disc { radius },
                ] {
                    for target in [0u8, 1] {
                        morph
                            .spread(&src, element, target, &mut out)
                            .expect("sized");
                        if radius <= 5 {
                            let want = brute(&src, element, target == 1);
                            assert_eq!(out, want, "{element:?} {target} {w}x{h}");
                        }
                        bytes.resize(w, h);
                        match element {
                            StructuringElement::Square { radius } => {
                                morph.spread_square(&src, radius, target, &mut bytes)
                            }
                            StructuringElement::Disc { radius } => {
                                morph.spread_disc(&src, radius, target, &mut bytes)
                            }
                        }
                        assert_eq!(out, bytes, "bytes {element:?} {target} {w}x{h}");
                    }
                }
            }
        }
        let empty = Mask::new(0, 5);
        morph
            .close(&empty, StructuringElement::Disc { radius: 2 }, &mut out)
            .expect("sized");
        assert_eq!((out.width, out.height, out.data.len()), (0, 5, 0));
    }

    #[test]
    fn close_and_open_compose_the_references() {
        let mut seed = 11;
        let mut morph = Morphology::new();
        let (mut out, mut in_place) = (Mask::default(), Mask::default());
        for _ in 0..20 {
            let src = random_mask(131, 17, 60, &mut seed);
            let element = StructuringElement::Disc { radius: 2 };
            morph.close(&src, element, &mut out).expect("sized");
            let want = brute(&brute(&src, element, true), element, false);
            assert_eq!(out, want);
            in_place.clone_from(&src);
            morph.close_in_place(&mut in_place, element).expect("sized");
            assert_eq!(in_place, want);
            // Closing is extensive: it never removes a positive pixel.
            assert!(src.data.iter().zip(&out.data).all(|(&s, &o)| o >= s));
            morph.open(&src, element, &mut out).expect("sized");
            assert_eq!(out, brute(&brute(&src, element, false), element, true));
            in_place.clone_from(&src);
            morph.open_in_place(&mut in_place, element).expect("sized");
            assert_eq!(in_place, out);
        }
    }

    #[test]
    fn closing_fills_small_holes_but_keeps_the_outline() {
        // A 40x30 floor patch on a 60x50 background, with 1-2 px holes punched into it.
        let floor = |x: u32, y: u32| (10..50).contains(&x) && (10..40).contains(&y);
        let holes = [(15, 15), (30, 20), (31, 20), (30, 21), (44, 33), (20, 35)];
        let src = Mask::from_fn(60, 50, |x, y| floor(x, y) && !holes.contains(&(x, y)));
        let mut closed = Mask::default();
        Morphology::new()
            .close(&src, StructuringElement::Disc { radius: 2 }, &mut closed)
            .expect("sized");
        assert_eq!(closed, Mask::from_fn(60, 50, floor));
        let broken = Mask {
            width: 4,
            height: 4,
            data: vec![0; 3],
        };
        let element = StructuringElement::Square { radius: 1 };
        assert!(
            Morphology::new()
                .close(&broken, element, &mut closed)
                .is_err()
        );
    }
}
