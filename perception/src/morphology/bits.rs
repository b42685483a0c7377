//! The bit-packed path of [`Morphology`](super::Morphology): 64 pixels per word (see the
//! parent module's docs).

use super::{Morphology, StructuringElement, isqrt};
use crate::mask::Mask;

impl Morphology {
    /// Packs `src` (any nonzero byte is positive; complemented when `invert`) into
    /// `bits_src`, row by row, pixel x of a row at bit x % 64 of word x / 64; bits past the
    /// row's end stay 0.
    pub(super) fn pack(&mut self, src: &Mask, invert: bool) {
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
    pub(super) fn unpack(&self, invert: bool, dst: &mut Mask) {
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
    pub(super) fn dilate_bits(&mut self, width: u32, height: u32, element: StructuringElement) {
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
}

/// The low `n` bits set (n <= 64).
fn low_bits(n: usize) -> u64 {
    if n >= 64 { u64::MAX } else { (1u64 << n) - 1 }
}

/// Eight bytes (little-endian in `x`) to eight bits, bit i set iff byte i is nonzero.
/// Each byte first becomes its top bit (set iff nonzero, with no carry between bytes),
/// moved to bit 0; the multiply then gathers byte i's bit into bit 56 + i, with no two
/// partial products overlapping.
pub(super) fn pack8(x: u64) -> u64 {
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
pub(super) fn complement_rows(bits: &mut [u64], width: usize) {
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
