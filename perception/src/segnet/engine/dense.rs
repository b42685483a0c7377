//! The allocation-free f32 product behind the engine's real-valued stem and head:
//! `out[co][p] = bias[co] + sum_r weight[co][r] * cols[r][p]`, register-blocked, with runtime
//! dispatch to AVX-512F (4 output channels x 64 columns per pass), AVX2 (1 x 64) or portable
//! code. Every version multiplies and then adds (never FMA) in the same order, so all give
//! the same bits: the engine's output does not depend on which one runs.
// Unsafe code: the `#[target_feature]` functions below are only called after
// `is_x86_feature_detected!` reported the feature (checked in each safe wrapper), and every
// unaligned load/store addresses a 64-element block whose bounds the enclosing slice
// indexing has already checked.
#![allow(unsafe_code)]

/// Columns per block of [`dense`]: 64 accumulators stay in registers (8 AVX2 registers).
const DENSE_BLOCK: usize = 64;

/// `out[co][p] = bias[co] + sum_r weight[co][r] * cols[r][p]` (summed in r order, starting
/// from the bias; `plane` columns), blocked so that the accumulators stay in registers.
/// Uses AVX-512 (4 output channels x 64 columns per pass) or AVX2 (1 x 64) when the CPU has
/// them; never FMA, so every version rounds like the scalar loop and gives the same bits.
pub fn dense(weight: &[f32], bias: &[f32], cols: &[f32], plane: usize, out: &mut [f32]) {
    let cout = bias.len();
    let rows = weight.len() / cout.max(1);
    assert!(
        weight.len() == rows * cout && cols.len() >= rows * plane,
        "dense: input sizes"
    );
    assert!(out.len() >= cout * plane, "dense: output size");
    if x86::has_avx512f() {
        x86::dense_avx512(weight, bias, cols, plane, out);
    } else if x86::has_avx2() {
        x86::dense_avx2(weight, bias, cols, plane, out);
    } else {
        dense_scalar(weight, bias, cols, plane, out);
    }
}

fn dense_scalar(weight: &[f32], bias: &[f32], cols: &[f32], plane: usize, out: &mut [f32]) {
    dense_tail(weight, bias, cols, plane, 0, out);
}

/// [`dense`] for columns `from..plane`, in blocks of [`DENSE_BLOCK`], portable.
fn dense_tail(
    weight: &[f32],
    bias: &[f32],
    cols: &[f32],
    plane: usize,
    from: usize,
    out: &mut [f32],
) {
    dense_range(weight, bias, cols, plane, from, plane, out);
}

/// [`dense`] for columns `from..to` (`out` rows are `plane` long), portable.
fn dense_range(
    weight: &[f32],
    bias: &[f32],
    cols: &[f32],
    plane: usize,
    from: usize,
    to: usize,
    out: &mut [f32],
) {
    let rows = weight.len() / bias.len().max(1);
    for p0 in (from..to).step_by(DENSE_BLOCK) {
        let n = DENSE_BLOCK.min(to - p0);
        for (co, &b) in bias.iter().enumerate() {
            let mut acc = [b; DENSE_BLOCK];
            for (r, &wv) in weight[co * rows..(co + 1) * rows].iter().enumerate() {
                let c = &cols[r * plane + p0..r * plane + p0 + n];
                for (a, &x) in acc.iter_mut().zip(c) {
                    *a += wv * x;
                }
            }
            out[co * plane + p0..co * plane + p0 + n].copy_from_slice(&acc[..n]);
        }
    }
}

/// Six planes (3 channels x 2 column parities) of an `h x w` image, each with a one-value
/// zero border: plane `(ci, parity)` holds input column `2 j + parity` at column `j + 1`
/// and input row `y` at row `y + 1`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PaddedPlanes {
    /// Values per plane row: `ceil(w / 2) + 2`.
    pub row: usize,
    /// Rows per plane: `h + 2`.
    pub rows: usize,
}

impl PaddedPlanes {
    /// The layout for an `h x w` image.
    pub fn new(h: usize, w: usize) -> Self {
        Self {
            row: w.div_ceil(2) + 2,
            rows: h + 2,
        }
    }

    /// Values in all six planes.
    pub fn len(&self) -> usize {
        6 * self.rows * self.row
    }

    /// Whether the layout holds nothing.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Offset of padded row `r` of plane `(ci, parity)`.
    pub fn start(&self, ci: usize, parity: usize, r: usize) -> usize {
        ((ci * 2 + parity) * self.rows + r) * self.row
    }
}

/// Whether [`conv3x3_s2`] computes the convolution of geometry `g` on this CPU: 3 input
/// channels, a 3x3 kernel, stride 2, padding 1, and AVX-512F.
pub fn conv3x3_s2_available(g: &super::super::layers::ConvGeom) -> bool {
    g.c == 3
        && g.k == 3
        && g.stride == 2
        && g.pad == 1
        && g.ho() > 0
        && g.wo() > 0
        && x86::has_avx512f()
}

/// `out[co][oy][ox] = bias[co] + sum_r weight[co][r] * x_r`, `r = (ci, ky, kx)` in that
/// order, `x_r` the input at row `2 oy + ky - 1`, column `2 ox + kx - 1` (0 outside): the
/// products and sums of [`dense`] on the im2col matrix, in the same order, read from
/// `planes` (see [`PaddedPlanes`]) instead. Needs AVX-512F ([`conv3x3_s2_available`]).
pub fn conv3x3_s2(
    weight: &[f32],
    bias: &[f32],
    planes: &[f32],
    layout: PaddedPlanes,
    (ho, wo): (usize, usize),
    out: &mut [f32],
) {
    let cout = bias.len();
    assert_eq!(weight.len(), cout * 27, "conv3x3_s2: weights");
    assert!(planes.len() >= layout.len(), "conv3x3_s2: planes");
    assert!(out.len() >= cout * ho * wo, "conv3x3_s2: output");
    // The last tap of the last output row and column stays inside its padded plane.
    assert!(
        2 * ho <= layout.rows && wo < layout.row,
        "conv3x3_s2: output larger than the planes"
    );
    assert!(x86::has_avx512f(), "conv3x3_s2 needs AVX-512F");
    x86::conv3x3_s2_avx512(weight, bias, planes, layout, (ho, wo), out);
}

/// Normalises the leading whole groups of 16 pixels of one RGBA image row `y` into the
/// padded parity planes (`lut[v]` for each of R, G, B; alpha skipped), with AVX-512F
/// gathers where the CPU has it; returns how many pixels it wrote (0 without AVX-512F, a
/// multiple of 16 otherwise). The caller writes the rest.
pub fn normalize_rgba_row(
    row: &[u8],
    lut: &[f32; 256],
    planes: &mut [f32],
    layout: PaddedPlanes,
    y: usize,
) -> usize {
    let w = row.len() / 4;
    let groups = w / 16;
    assert!(planes.len() >= layout.len(), "normalize: planes");
    assert!(
        y + 2 <= layout.rows && w.div_ceil(2) + 2 <= layout.row,
        "normalize: row"
    );
    if groups == 0 || !x86::has_avx512f() {
        return 0;
    }
    x86::normalize_rgba_row_avx512(&row[..64 * groups], lut, planes, layout, y);
    16 * groups
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use std::arch::x86_64::*;

    pub fn has_avx2() -> bool {
        is_x86_feature_detected!("avx2")
    }

    pub fn has_avx512f() -> bool {
        is_x86_feature_detected!("avx512f")
    }

    pub fn dense_avx512(weight: &[f32], bias: &[f32], cols: &[f32], plane: usize, out: &mut [f32]) {
        assert!(has_avx512f(), "AVX-512F not available");
        // SAFETY: feature checked just above; bounds asserted by the caller (`dense`).
        unsafe { dense_avx512_impl(weight, bias, cols, plane, out) }
    }

    /// Full 64-column blocks, 4 output channels at a time (16 accumulators; each column
    /// load serves 4 channels); remaining channels and tail columns as in the scalar loop.
    #[target_feature(enable = "avx512f")]
    unsafe fn dense_avx512_impl(
        weight: &[f32],
        bias: &[f32],
        cols: &[f32],
        plane: usize,
        out: &mut [f32],
    ) {
        const B: usize = super::DENSE_BLOCK;
        let cout = bias.len();
        let rows = weight.len() / cout.max(1);
        let full = plane / B * B;
        let quads = cout / 4 * 4;
        for p0 in (0..full).step_by(B) {
            for co in (0..quads).step_by(4) {
                let mut acc = [[_mm512_setzero_ps(); 4]; 4];
                for (q, a) in acc.iter_mut().enumerate() {
                    *a = [_mm512_set1_ps(bias[co + q]); 4];
                }
                for r in 0..rows {
                    let c = &cols[r * plane + p0..r * plane + p0 + B];
                    // SAFETY: `c` has 64 elements; 16 i + 16 <= 64.
                    let x: [__m512; 4] =
                        std::array::from_fn(|i| unsafe { _mm512_loadu_ps(c.as_ptr().add(16 * i)) });
                    for (q, a) in acc.iter_mut().enumerate() {
                        let wv = _mm512_set1_ps(weight[(co + q) * rows + r]);
                        for (ai, xi) in a.iter_mut().zip(&x) {
                            *ai = _mm512_add_ps(*ai, _mm512_mul_ps(wv, *xi));
                        }
                    }
                }
                for (q, a) in acc.iter().enumerate() {
                    let o = &mut out[(co + q) * plane + p0..(co + q) * plane + p0 + B];
                    for (i, ai) in a.iter().enumerate() {
                        // SAFETY: `o` has 64 elements; 16 i + 16 <= 64.
                        unsafe { _mm512_storeu_ps(o.as_mut_ptr().add(16 * i), *ai) };
                    }
                }
            }
        }
        // Channels beyond the last group of 4, over the full blocks, then every tail column.
        if quads < cout {
            let (w_rest, b_rest) = (&weight[quads * rows..], &bias[quads..]);
            super::dense_range(
                w_rest,
                b_rest,
                cols,
                plane,
                0,
                full,
                &mut out[quads * plane..],
            );
        }
        if full < plane {
            super::dense_tail(weight, bias, cols, plane, full, out);
        }
    }

    pub fn conv3x3_s2_avx512(
        weight: &[f32],
        bias: &[f32],
        planes: &[f32],
        layout: super::PaddedPlanes,
        size: (usize, usize),
        out: &mut [f32],
    ) {
        assert!(has_avx512f(), "AVX-512F not available");
        // SAFETY: feature checked just above; sizes asserted by the caller.
        unsafe { conv3x3_s2_avx512_impl(weight, bias, planes, layout, size, out) }
    }

    /// Per output row, up to 80 columns (5 registers) at a time, 4 output channels per
    /// pass: 20 accumulators, each tap's 5 input registers loaded once for 4 channels.
    #[allow(clippy::needless_range_loop)]
    // reason: fixed-count index loops keep the 20 accumulators in registers (an iterator version spilled them and ran 1.5x slower)
    #[target_feature(enable = "avx512f")]
    unsafe fn conv3x3_s2_avx512_impl(
        weight: &[f32],
        bias: &[f32],
        planes: &[f32],
        layout: super::PaddedPlanes,
        (ho, wo): (usize, usize),
        out: &mut [f32],
    ) {
        const V: usize = 5;
        let cout = bias.len();
        let plane = ho * wo;
        // Offsets of the 27 taps from an output row's first input value: plane, row and
        // column (see the module-level layout).
        let taps: [usize; 27] = std::array::from_fn(|r| {
            let (ci, ky, kx) = (r / 9, r / 3 % 3, r % 3);
            layout.start(ci, usize::from(kx != 1), ky) + usize::from(kx != 0)
        });
        let row_step = 2 * layout.row;
        let p = planes.as_ptr();
        for oy in 0..ho {
            for c0 in (0..wo).step_by(16 * V) {
                let n = (wo - c0).min(16 * V);
                let masks: [u16; V] = std::array::from_fn(|v| {
                    let lanes = n.saturating_sub(16 * v).min(16);
                    if lanes == 16 {
                        u16::MAX
                    } else {
                        (1u16 << lanes) - 1
                    }
                });
                let base = oy * row_step + c0;
                let mut co = 0;
                while co < cout {
                    let nq = (cout - co).min(4);
                    let b: [f32; 4] = std::array::from_fn(|q| bias[co + q.min(nq - 1)]);
                    let wrow: [&[f32]; 4] =
                        std::array::from_fn(|q| &weight[(co + q.min(nq - 1)) * 27..][..27]);
                    let mut acc = [[_mm512_setzero_ps(); V]; 4];
                    for q in 0..4 {
                        for v in 0..V {
                            acc[q][v] = _mm512_set1_ps(b[q]);
                        }
                    }
                    for r in 0..27 {
                        let src = base + taps[r];
                        debug_assert!(src + n <= planes.len());
                        let mut x = [_mm512_setzero_ps(); V];
                        for v in 0..V {
                            // SAFETY: lanes past `n` are masked off, and `src + n` stays
                            // inside `planes` (the caller checked the layout's size).
                            x[v] = unsafe {
                                _mm512_maskz_loadu_ps(masks[v], p.add(src + (16 * v).min(n)))
                            };
                        }
                        for q in 0..4 {
                            let wv = _mm512_set1_ps(wrow[q][r]);
                            for v in 0..V {
                                acc[q][v] = _mm512_add_ps(acc[q][v], _mm512_mul_ps(wv, x[v]));
                            }
                        }
                    }
                    for q in 0..nq {
                        let o = &mut out[(co + q) * plane + oy * wo + c0..][..n];
                        for v in 0..V {
                            // SAFETY: the mask keeps the store inside `o`.
                            unsafe {
                                _mm512_mask_storeu_ps(
                                    o.as_mut_ptr().add((16 * v).min(n)),
                                    masks[v],
                                    acc[q][v],
                                )
                            };
                        }
                    }
                    co += nq;
                }
            }
        }
    }

    pub fn normalize_rgba_row_avx512(
        row: &[u8],
        lut: &[f32; 256],
        planes: &mut [f32],
        layout: super::PaddedPlanes,
        y: usize,
    ) {
        assert!(has_avx512f(), "AVX-512F not available");
        assert!(row.len().is_multiple_of(64), "whole groups of 16 pixels");
        // SAFETY: feature checked just above; every store below addresses
        // `start .. start + 8` of plane row y + 1 with start + 8 <= the row's end (asserted
        // by the caller: the row holds ceil(w / 2) + 2 values).
        unsafe { normalize_rgba_row_avx512_impl(row, lut, planes, layout, y) }
    }

    /// Per 16 pixels: one 64-byte load; per channel, the byte of each pixel's 32-bit lane,
    /// reordered evens then odds, as gather indices into `lut`; lanes 0-7 go to the even
    /// plane, 8-15 to the odd one.
    #[target_feature(enable = "avx512f")]
    unsafe fn normalize_rgba_row_avx512_impl(
        row: &[u8],
        lut: &[f32; 256],
        planes: &mut [f32],
        layout: super::PaddedPlanes,
        y: usize,
    ) {
        let evens_first = _mm512_setr_epi32(0, 2, 4, 6, 8, 10, 12, 14, 1, 3, 5, 7, 9, 11, 13, 15);
        let byte = _mm512_set1_epi32(0xff);
        let out = planes.as_mut_ptr();
        for (g, px) in row.chunks_exact(64).enumerate() {
            // SAFETY: `px` is 64 bytes.
            let v = unsafe { _mm512_loadu_si512(px.as_ptr().cast()) };
            let v = _mm512_permutexvar_epi32(evens_first, v);
            for ci in 0..3 {
                let idx = _mm512_and_si512(_mm512_srli_epi32::<0>(v), byte);
                let idx = match ci {
                    0 => idx,
                    1 => _mm512_and_si512(_mm512_srli_epi32::<8>(v), byte),
                    _ => _mm512_and_si512(_mm512_srli_epi32::<16>(v), byte),
                };
                // SAFETY: every index is a byte, below the table's 256 entries.
                let vals = unsafe { _mm512_i32gather_ps::<4>(idx, lut.as_ptr()) };
                let odd = _mm512_shuffle_f32x4::<0b11_10_11_10>(vals, vals);
                for (parity, lanes) in [(0, vals), (1, odd)] {
                    let start = layout.start(ci, parity, y + 1) + 1 + 8 * g;
                    debug_assert!(start + 8 <= planes.len());
                    // SAFETY: see the caller's note; only the low 8 lanes are stored.
                    unsafe { _mm512_mask_storeu_ps(out.add(start), 0x00ff, lanes) };
                }
            }
        }
    }

    pub fn dense_avx2(weight: &[f32], bias: &[f32], cols: &[f32], plane: usize, out: &mut [f32]) {
        assert!(has_avx2(), "AVX2 not available");
        // SAFETY: feature checked just above; the body is safe slice code.
        unsafe { dense_avx2_impl(weight, bias, cols, plane, out) }
    }

    /// Full 64-column blocks with 8 AVX2 accumulators (multiply, then add: the scalar
    /// rounding); the tail columns through the scalar loop.
    #[target_feature(enable = "avx2")]
    unsafe fn dense_avx2_impl(
        weight: &[f32],
        bias: &[f32],
        cols: &[f32],
        plane: usize,
        out: &mut [f32],
    ) {
        let rows = weight.len() / bias.len().max(1);
        let full = plane / super::DENSE_BLOCK * super::DENSE_BLOCK;
        for p0 in (0..full).step_by(super::DENSE_BLOCK) {
            for (co, &b) in bias.iter().enumerate() {
                let mut acc = [_mm256_set1_ps(b); 8];
                for r in 0..rows {
                    let wv = _mm256_set1_ps(weight[co * rows + r]);
                    let c = &cols[r * plane + p0..r * plane + p0 + super::DENSE_BLOCK];
                    for (i, a) in acc.iter_mut().enumerate() {
                        // SAFETY: `c` has 64 elements; 8 i + 8 <= 64.
                        let x = unsafe { _mm256_loadu_ps(c.as_ptr().add(8 * i)) };
                        *a = _mm256_add_ps(*a, _mm256_mul_ps(wv, x));
                    }
                }
                let o = &mut out[co * plane + p0..co * plane + p0 + super::DENSE_BLOCK];
                for (i, a) in acc.iter().enumerate() {
                    // SAFETY: `o` has 64 elements; 8 i + 8 <= 64.
                    unsafe { _mm256_storeu_ps(o.as_mut_ptr().add(8 * i), *a) };
                }
            }
        }
        if full < plane {
            super::dense_tail(weight, bias, cols, plane, full, out);
        }
    }
}

#[cfg(not(target_arch = "x86_64"))]
mod x86 {
    pub fn has_avx2() -> bool {
        false
    }
    pub fn dense_avx2(weight: &[f32], bias: &[f32], cols: &[f32], plane: usize, out: &mut [f32]) {
        super::dense_scalar(weight, bias, cols, plane, out)
    }
    pub fn has_avx512f() -> bool {
        false
    }
    pub fn normalize_rgba_row_avx512(
        _: &[u8],
        _: &[f32; 256],
        _: &mut [f32],
        _: super::PaddedPlanes,
        _: usize,
    ) {
        unreachable!("only offered with AVX-512F")
    }
    pub fn conv3x3_s2_avx512(
        _: &[f32],
        _: &[f32],
        _: &[f32],
        _: super::PaddedPlanes,
        _: (usize, usize),
        _: &mut [f32],
    ) {
        unreachable!("conv3x3_s2 is only offered with AVX-512F")
    }
    pub fn dense_avx512(weight: &[f32], bias: &[f32], cols: &[f32], plane: usize, out: &mut [f32]) {
        super::dense_scalar(weight, bias, cols, plane, out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dense_paths_give_identical_bits() {
        let (cout, rows, plane) = (5, 27, 150);
        let w: Vec<f32> = (0..cout * rows).map(|i| (i as f32 * 0.37).sin()).collect();
        let b: Vec<f32> = (0..cout).map(|i| i as f32 * 0.1).collect();
        let c: Vec<f32> = (0..rows * plane).map(|i| (i as f32 * 0.11).cos()).collect();
        let (mut x, mut y) = (vec![0.0; cout * plane], vec![0.0; cout * plane]);
        dense(&w, &b, &c, plane, &mut x);
        dense_scalar(&w, &b, &c, plane, &mut y);
        assert!(x.iter().zip(&y).all(|(p, q)| p.to_bits() == q.to_bits()));
        let naive: f32 = b[2]
            + (0..rows)
                .map(|r| w[2 * rows + r] * c[r * plane + 7])
                .sum::<f32>();
        assert!((x[2 * plane + 7] - naive).abs() < 1e-4);
    }
}
