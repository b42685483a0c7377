//! Bit-packed activations and the binary convolution built on [`super::simd`].
//!
//! Layout: a [`Packed`] map stores 64 channels per `u64`, pixel-major
//! (`data[(y * w + x) * words + c / 64]`, bit `c % 64`), bit 1 meaning +1 (x >= 0, sign(0)
//! = +1 as in Binary-SegNet Eq. 2) and 0 meaning -1; unused channel bits are 0. Weights use
//! the same encoding, so a bit that differs is a product of -1 and, over the valid taps,
//! `acc = n_valid - 2 popcount(patch ^ w)` with `n_valid = valid_taps * cin` (padding
//! channels agree, contributing 0). Taps outside the image (zero padding in training)
//! contribute 0: their patch words are 0, and the popcount of the weight words they were
//! compared with is subtracted again.
//!
//! Epilogues: [`affine`] (`scale * acc + bias`, f32 out) or the sign of it as one output bit.
//! The sign is an integer threshold on `acc` found by bisection on the very f32 expression
//! [`sign_bit`] evaluates (`scale * acc + bias` is monotone in `acc`), so the two agree for
//! every `acc`, bit for bit: batch norm folded into per-channel sign thresholds.

use super::fold::{FoldedConv, FoldedKind};
use super::simd::{
    Fields, FusedLayer, KernelPath, RowEpilogue, affine_row, fused_affine_row, fused_threshold_row,
    pack_signs_row, threshold_row, xor_popcount_fields,
};
pub use super::simd::{affine, sign_bit};

/// A bit-packed activation map with a zero border (see the module docs).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Packed {
    /// Channels.
    pub c: usize,
    /// Height (without the border).
    pub h: usize,
    /// Width (without the border).
    pub w: usize,
    /// Border width in pixels: the padding of the convolutions that read this map.
    pub pad: usize,
    /// Words per pixel, `ceil(c / 64)`.
    pub words: usize,
    /// `(h + 2 pad) * (w + 2 pad) * words` words; the border stays zero.
    pub data: Vec<u64>,
}

impl Packed {
    /// A zeroed map of `c` channels, `h x w` pixels and a `pad`-pixel zero border.
    pub fn new(c: usize, h: usize, w: usize, pad: usize) -> Self {
        let words = c.div_ceil(64);
        Self {
            c,
            h,
            w,
            pad,
            words,
            data: vec![0; (h + 2 * pad) * (w + 2 * pad) * words],
        }
    }

    /// Offset of pixel (y, x)'s first word.
    pub fn offset(&self, y: usize, x: usize) -> usize {
        ((y + self.pad) * (self.w + 2 * self.pad) + x + self.pad) * self.words
    }

    /// Packs the signs of a `[c, h, w]` f32 map (same size as `self`) into `self`. Works
    /// channel by channel over one image row at a time (contiguous reads, vectorisable),
    /// then moves the row's words into place.
    pub fn pack_from(&mut self, x: &[f32], row: &mut [u64]) {
        let plane = self.h * self.w;
        assert_eq!(x.len(), self.c * plane, "pack: input size");
        assert!(row.len() >= self.w, "pack: row buffer");
        let row = &mut row[..self.w];
        for y in 0..self.h {
            for wi in 0..self.words {
                row.fill(0);
                for (b, ch) in (wi * 64..(wi * 64 + 64).min(self.c)).enumerate() {
                    let src = &x[ch * plane + y * self.w..ch * plane + (y + 1) * self.w];
                    for (r, &v) in row.iter_mut().zip(src) {
                        *r |= u64::from(v >= 0.0) << b;
                    }
                }
                let o = self.offset(y, 0) + wi;
                for (xx, &r) in row.iter().enumerate() {
                    self.data[o + xx * self.words] = r;
                }
            }
        }
    }

    /// Packs the signs of a pixel-major `[h, w, c]` f32 map into `self`.
    pub fn pack_from_hwc(&mut self, x: &[f32]) {
        assert_eq!(x.len(), self.c * self.h * self.w, "pack: input size");
        let row = self.w * self.c;
        for y in 0..self.h {
            let o = self.offset(y, 0);
            let dst = &mut self.data[o..o + self.w * self.words];
            pack_signs_row(&x[y * row..(y + 1) * row], self.c, self.words, dst);
        }
    }

    /// The +1/-1 value of channel `ch` at interior pixel `p = y * w + x`.
    pub fn get(&self, ch: usize, p: usize) -> bool {
        let o = self.offset(p / self.w, p % self.w);
        self.data[o + ch / 64] >> (ch % 64) & 1 == 1
    }
}

/// How an output bit follows from `acc`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Threshold {
    AtLeast(i32),
    AtMost(i32),
    Never,
}

impl Threshold {
    /// The threshold equivalent to [`sign_bit`] for `acc` in `[-n, n]`.
    fn find(scale: f32, bias: f32, n: i32) -> Self {
        let pred = |a: i32| sign_bit(a, scale, bias);
        let (lo_true, hi_true) = (pred(-n), pred(n));
        if !lo_true && !hi_true && !(-n..=n).any(pred) {
            return Threshold::Never;
        }
        if hi_true && (!lo_true || scale > 0.0) {
            // Non-decreasing: smallest a with pred(a).
            let (mut lo, mut hi) = (-n, n);
            while lo < hi {
                let mid = lo + (hi - lo) / 2;
                if pred(mid) { hi = mid } else { lo = mid + 1 }
            }
            Threshold::AtLeast(lo)
        } else {
            // Non-increasing: largest a with pred(a).
            let (mut lo, mut hi) = (-n, n);
            while lo < hi {
                let mid = lo + (hi - lo + 1) / 2;
                if pred(mid) { lo = mid } else { hi = mid - 1 }
            }
            Threshold::AtMost(lo)
        }
    }

    #[cfg(test)]
    fn bit(self, acc: i32) -> bool {
        let (t, flip) = self.branchless();
        (acc >= t) != flip
    }

    /// `(t, flip)` with `bit = (acc >= t) != flip` (acc is never near `i32::MAX`).
    fn branchless(self) -> (i32, bool) {
        match self {
            Threshold::AtLeast(t) => (t, false),
            Threshold::AtMost(t) => (t + 1, true),
            Threshold::Never => (i32::MAX, false),
        }
    }
}

/// The input of a narrow binary convolution (one word per pixel, `k * cin` bits fit in
/// fewer words than `k`), rearranged so that a kernel row is one run of bits: word group
/// `(r, c)` holds the `k` pixels `(r - pad, c - pad + kx)` of the input, pixel `kx` at bits
/// `kx * cin..(kx + 1) * cin` (zero outside the image). A 3x3 layer of 16 channels then
/// reads 3 words per output pixel instead of 9, 32 channels 6 instead of 9. The popcounts
/// are the same integers: the same bit pairs are compared, only grouped into other words.
#[derive(Clone, Debug)]
struct Hcat {
    /// Words per group: `ceil(k * cin / 64)`.
    words: usize,
    cin: usize,
    h: usize,
    w: usize,
    /// `(h + 2 pad) x w` groups.
    data: Vec<u64>,
}

impl Hcat {
    /// Whether the layer gains from it and has its shape: single-word pixels, fewer words
    /// per kernel row, "same" padding (`k = 2 pad + 1`), so that every output pixel's
    /// field starts inside the image's columns.
    fn fits(f: &FoldedConv, w: usize, wo: usize) -> bool {
        let words = (f.k * f.cin).div_ceil(64);
        let same = 2 * f.pad + 1 == f.k;
        f.k > 1 && f.cin <= 64 && words < f.k && same && wo > 0 && (wo - 1) * f.stride < w
    }

    fn new(f: &FoldedConv, h: usize, w: usize) -> Self {
        let words = (f.k * f.cin).div_ceil(64);
        Self {
            words,
            cin: f.cin,
            h,
            w,
            data: vec![0; (h + 2 * f.pad) * w * words],
        }
    }

    /// Rearranges `x` (one word per pixel, a border of at least `pad`).
    fn fill(&mut self, x: &Packed, k: usize, pad: usize) {
        debug_assert_eq!(x.words, 1, "hcat needs single-word pixels");
        let xw = x.w + 2 * x.pad;
        let d = x.pad - pad;
        let (words, cin) = (self.words, self.cin);
        for (r, out) in self.data.chunks_exact_mut(self.w * words).enumerate() {
            // Input row r - pad, column c - pad + kx: bordered row r + d, column c + d + kx.
            let src = &x.data[(r + d) * xw + d..(r + d + 1) * xw];
            out.fill(0);
            for kx in 0..k {
                let (word, shift) = ((kx * cin) / 64, (kx * cin) % 64);
                let spill = shift + cin > 64;
                for (group, &v) in out.chunks_exact_mut(words).zip(&src[kx..]) {
                    group[word] |= v << shift;
                    if spill {
                        group[word + 1] |= v >> (64 - shift);
                    }
                }
            }
        }
        debug_assert_eq!(self.data.len(), (self.h + 2 * pad) * self.w * words);
    }
}

/// A binary convolution for one input size, with preallocated scratch (see the module
/// docs). Border handling is precomputed: each output pixel has a pattern (which taps fall
/// outside the image), and each pattern an integer offset per channel such that
/// `acc = offset - 2 popcount(patch ^ w)`, and for bit outputs a popcount limit such that
/// `bit = (popcount <= limit) != flip`, equivalent to the threshold on `acc`.
#[derive(Clone, Debug)]
pub struct BinConv {
    /// Input channels.
    pub cin: usize,
    /// Output channels.
    pub cout: usize,
    /// Kernel size.
    pub k: usize,
    /// Stride.
    pub stride: usize,
    /// Padding.
    pub pad: usize,
    h: usize,
    w: usize,
    ho: usize,
    wo: usize,
    words: usize,
    cout_pad: usize,
    /// `[tap * words + j][cout_pad]` weight words, or with `hcat`
    /// `[ky * hcat.words + j][cout_pad]`.
    weights: Vec<u64>,
    /// The row-concatenated input of a narrow layer (see [`Hcat`]).
    hcat: Option<Hcat>,
    /// Pattern index of each output pixel, `ho * wo`.
    pattern: Vec<u16>,
    /// `[pattern][cout_pad]`: `acc = offset - 2 pop`.
    offsets: Vec<i32>,
    /// `[pattern][cout_pad]`: output bit before `flip` is `pop <= limit`.
    limits: Vec<i32>,
    /// Per output word, the channels whose bit is inverted (thresholds of the "at most" kind).
    flips: Vec<u64>,
    scale: Vec<f32>,
    bias: Vec<f32>,
    pops: Vec<u32>,
    vals: Vec<f32>,
}

impl BinConv {
    /// Packs a folded binary convolution for `h x w` inputs; `None` for a real one.
    pub fn new(f: &FoldedConv, h: usize, w: usize) -> Option<Self> {
        let FoldedKind::Binary { signs, scale, bias } = &f.kind else {
            return None;
        };
        Some(Self::from_parts(f, signs, scale, bias, h, w))
    }

    /// Packs the geometry of `f` with the given weight signs and affine.
    pub fn from_parts(
        f: &FoldedConv,
        signs: &[i8],
        scale: &[f32],
        bias: &[f32],
        h: usize,
        w: usize,
    ) -> Self {
        let words = f.cin.div_ceil(64);
        let cout_pad = f.cout.div_ceil(8) * 8;
        let taps = f.k * f.k;
        let (ho, wo) = f.out_hw(h, w);
        let hcat = Hcat::fits(f, w, wo).then(|| Hcat::new(f, h, w));
        let row_words = hcat.as_ref().map_or(f.k * words, |hc| hc.words);
        let mut weights = vec![0u64; f.k * row_words * cout_pad];
        let mut tap_pop = vec![0i32; taps * cout_pad];
        for co in 0..f.cout {
            for ci in 0..f.cin {
                for t in 0..taps {
                    if signs[(co * f.cin + ci) * taps + t] > 0 {
                        // Bit `kx * cin + ci` of kernel row ky (hcat), or word `ci / 64`
                        // of tap t.
                        let (ky, kx) = (t / f.k, t % f.k);
                        let bit = match hcat {
                            Some(_) => kx * f.cin + ci,
                            None => kx * words * 64 + ci,
                        };
                        let row = ky * row_words + bit / 64;
                        weights[row * cout_pad + co] |= 1 << (bit % 64);
                        tap_pop[t * cout_pad + co] += 1;
                    }
                }
            }
        }
        // Valid-tap mask of every output pixel, deduplicated into patterns.
        let mut masks: Vec<u32> = Vec::new();
        let mut pattern = Vec::with_capacity(ho * wo);
        for oy in 0..ho {
            for ox in 0..wo {
                let mut mask = 0u32;
                for ky in 0..f.k {
                    for kx in 0..f.k {
                        let iy = (oy * f.stride + ky) as isize - f.pad as isize;
                        let ix = (ox * f.stride + kx) as isize - f.pad as isize;
                        if iy >= 0 && ix >= 0 && iy < h as isize && ix < w as isize {
                            mask |= 1 << (ky * f.k + kx);
                        }
                    }
                }
                let idx = masks.iter().position(|&m| m == mask).unwrap_or_else(|| {
                    masks.push(mask);
                    masks.len() - 1
                });
                pattern.push(idx as u16);
            }
        }
        let n = (taps * f.cin) as i32;
        let thresholds: Vec<(i32, bool)> = (0..f.cout)
            .map(|c| Threshold::find(scale[c], bias[c], n).branchless())
            .collect();
        let mut offsets = vec![0i32; masks.len() * cout_pad];
        let mut limits = vec![-1i32; masks.len() * cout_pad];
        for (p, &mask) in masks.iter().enumerate() {
            let n_valid = mask.count_ones() as i32 * f.cin as i32;
            for co in 0..f.cout {
                let corr: i32 = (0..taps)
                    .filter(|t| mask >> t & 1 == 0)
                    .map(|t| tap_pop[t * cout_pad + co])
                    .sum();
                let off = n_valid + 2 * corr;
                offsets[p * cout_pad + co] = off;
                // off - 2 pop >= t  <=>  pop <= floor((off - t) / 2).
                let lim = (i64::from(off) - i64::from(thresholds[co].0)).div_euclid(2);
                limits[p * cout_pad + co] = lim.clamp(-1, i64::from(i32::MAX)) as i32;
            }
        }
        let out_words = f.cout.div_ceil(64);
        let mut flips = vec![0u64; out_words];
        for (co, &(_, flip)) in thresholds.iter().enumerate() {
            flips[co / 64] |= u64::from(flip) << (co % 64);
        }
        Self {
            cin: f.cin,
            cout: f.cout,
            k: f.k,
            stride: f.stride,
            pad: f.pad,
            h,
            w,
            ho,
            wo,
            words,
            cout_pad,
            weights,
            hcat,
            pattern,
            offsets,
            limits,
            flips,
            scale: scale.to_vec(),
            bias: bias.to_vec(),
            pops: vec![0; wo * cout_pad],
            vals: vec![0.0; wo * cout_pad],
        }
    }

    /// Output size `(ho, wo)`.
    pub fn out_hw(&self) -> (usize, usize) {
        (self.ho, self.wo)
    }

    /// Where the receptive fields of output row `oy` lie: the source words (the
    /// row-concatenated input of a narrow layer, or the bordered input) and their layout.
    fn fields<'a>(&'a self, x: &'a Packed, oy: usize) -> (&'a [u64], Fields) {
        if let Some(hc) = &self.hcat {
            let fields = Fields {
                n: self.wo,
                px_stride: self.stride * hc.words,
                segs: self.k,
                seg_stride: self.w * hc.words,
                seg_len: hc.words,
            };
            let start = oy * self.stride * self.w * hc.words;
            return (&hc.data[start..], fields);
        }
        let d = x.pad - self.pad;
        let row_words = (x.w + 2 * x.pad) * self.words;
        let start = ((oy * self.stride + d) * (x.w + 2 * x.pad) + d) * self.words;
        let fields = Fields {
            n: self.wo,
            px_stride: self.stride * self.words,
            segs: self.k,
            seg_stride: row_words,
            seg_len: self.k * self.words,
        };
        (&x.data[start..], fields)
    }

    /// Runs the kernel over output row `oy`, reading the receptive fields straight from
    /// the bordered input, leaving the popcounts in `pops`.
    fn row(&mut self, path: KernelPath, x: &Packed, oy: usize) {
        let mut pops = std::mem::take(&mut self.pops);
        let (src, fields) = self.fields(x, oy);
        xor_popcount_fields(path, src, fields, &self.weights, self.cout_pad, &mut pops);
        self.pops = pops;
    }

    /// Checks `x` against the layer and, for a narrow layer, concatenates its rows.
    fn prepare(&mut self, x: &Packed) {
        assert_eq!(x.c, self.cin, "binary conv channels");
        assert_eq!((x.h, x.w), (self.h, self.w), "binary conv input size");
        assert!(x.pad >= self.pad, "binary conv input border too narrow");
        if let Some(hc) = &mut self.hcat {
            hc.fill(x, self.k, self.pad);
        }
    }

    /// The popcounts of the row [`BinConv::row`] just computed, with the patterns of
    /// output row `oy`.
    fn epilogue(&self, oy: usize) -> RowEpilogue<'_> {
        RowEpilogue {
            pops: &self.pops,
            cout_pad: self.cout_pad,
            cout: self.cout,
            patterns: &self.pattern[oy * self.wo..(oy + 1) * self.wo],
        }
    }

    /// Convolves `x` into bits: `out` gets sign(scale acc + bias) per channel.
    pub fn run_bits(&mut self, path: KernelPath, x: &Packed, out: &mut Packed) {
        self.prepare(x);
        assert_eq!(
            (out.c, out.h, out.w),
            (self.cout, self.ho, self.wo),
            "binary conv output"
        );
        let wo = self.wo;
        for oy in 0..self.ho {
            // A row of output pixels is contiguous inside the border.
            let base = out.offset(oy, 0);
            let words = &mut out.data[base..base + wo * out.words];
            let (src, fields) = self.fields(x, oy);
            let layer = FusedLayer {
                weights: &self.weights,
                cout: self.cout,
                patterns: &self.pattern[oy * wo..(oy + 1) * wo],
            };
            if fused_threshold_row(path, src, fields, layer, &self.limits, &self.flips, words) {
                continue;
            }
            self.row(path, x, oy);
            let e = self.epilogue(oy);
            threshold_row(e, &self.limits, &self.flips, words);
        }
    }

    /// Convolves `x` into pixel-major f32 values `[ho, wo, cout]`: `scale acc + bias`.
    pub fn run_f32_hwc(&mut self, path: KernelPath, x: &Packed, out: &mut [f32]) {
        self.hwc(path, x, None, out);
    }

    /// [`BinConv::run_f32_hwc`] plus a residual: `out = (scale acc + bias) + residual`, in
    /// one pass (the sum a residual block's separate addition gives, bit for bit).
    pub fn run_f32_hwc_add(
        &mut self,
        path: KernelPath,
        x: &Packed,
        residual: &[f32],
        out: &mut [f32],
    ) {
        assert_eq!(residual.len(), out.len(), "binary conv residual size");
        self.hwc(path, x, Some(residual), out);
    }

    fn hwc(&mut self, path: KernelPath, x: &Packed, residual: Option<&[f32]>, out: &mut [f32]) {
        self.prepare(x);
        let (wo, cout) = (self.wo, self.cout);
        assert_eq!(out.len(), cout * self.ho * wo, "binary conv output size");
        let row = wo * cout;
        for oy in 0..self.ho {
            let dst = &mut out[oy * row..(oy + 1) * row];
            let residual = residual.map(|r| &r[oy * row..(oy + 1) * row]);
            let (src, fields) = self.fields(x, oy);
            let layer = FusedLayer {
                weights: &self.weights,
                cout,
                patterns: &self.pattern[oy * wo..(oy + 1) * wo],
            };
            let affine = (&self.offsets[..], &self.scale[..], &self.bias[..]);
            if fused_affine_row(path, src, fields, layer, affine, residual, dst) {
                continue;
            }
            self.row(path, x, oy);
            let e = self.epilogue(oy);
            affine_row(e, &self.offsets, &self.scale, &self.bias, residual, dst);
        }
    }

    /// Convolves `x` into f32 values `[cout, ho, wo]`: `scale acc + bias`.
    pub fn run_f32(&mut self, path: KernelPath, x: &Packed, out: &mut [f32]) {
        self.prepare(x);
        let (wo, plane) = (self.wo, self.ho * self.wo);
        assert_eq!(out.len(), self.cout * plane, "binary conv output size");
        let cp = self.cout_pad;
        for oy in 0..self.ho {
            self.row(path, x, oy);
            // Pixel-major values for the row (vectorisable), then channel-major stores.
            let cout = self.cout;
            let (scale, bias) = (&self.scale[..cout], &self.bias[..cout]);
            for ox in 0..wo {
                let pat = usize::from(self.pattern[oy * wo + ox]);
                let off = &self.offsets[pat * cp..pat * cp + cout];
                let pop = &self.pops[ox * cp..ox * cp + cout];
                let vals = &mut self.vals[ox * cp..ox * cp + cout];
                for i in 0..cout {
                    vals[i] = affine(off[i] - 2 * pop[i] as i32, scale[i], bias[i]);
                }
            }
            for co in 0..self.cout {
                let dst = &mut out[co * plane + oy * wo..co * plane + (oy + 1) * wo];
                for (ox, d) in dst.iter_mut().enumerate() {
                    *d = self.vals[ox * cp + co];
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thresholds_agree_with_the_f32_predicate() {
        let cases = [
            (0.37, -1.2),
            (-0.8, 3.3),
            (1e-3, 0.0),
            (-2.0, -0.0),
            (0.0, 1.0),
            (0.0, -1.0),
            (f32::NAN, 0.0),
            (3.0, 1e6),
            (0.1, -0.1),
        ];
        for (s, b) in cases {
            let t = Threshold::find(s, b, 300);
            for a in -300..=300 {
                assert_eq!(t.bit(a), sign_bit(a, s, b), "scale {s} bias {b} acc {a}");
            }
        }
    }

    #[test]
    fn packing_round_trips_signs() {
        let x: Vec<f32> = (0..70 * 6).map(|i| ((i * 37) % 11) as f32 - 5.0).collect();
        let mut p = Packed::new(70, 2, 3, 1);
        p.pack_from(&x, &mut [0; 3]);
        for ch in 0..70 {
            for px in 0..6 {
                assert_eq!(p.get(ch, px), x[ch * 6 + px] >= 0.0);
            }
        }
    }
}
