//! The AVX2 kernels: the nibble-lookup popcount, its fused epilogues, the sign packing.

use std::arch::x86_64::*;

use super::super::{Fields, FusedLayer};
use super::has_avx2;

/// The AVX-512 sign packing on AVX2: one compare and one move-mask per 8 channels (the
/// tail of a pixel whose channel count is not a multiple of 8 bit by bit).
pub fn pack_avx2(x: &[f32], c: usize, words: usize, out: &mut [u64]) {
    assert!(has_avx2(), "AVX2 not available");
    // SAFETY: feature checked just above; bounds asserted by the caller.
    unsafe { pack_avx2_impl(x, c, words, out) }
}

#[target_feature(enable = "avx2")]
unsafe fn pack_avx2_impl(x: &[f32], c: usize, words: usize, out: &mut [u64]) {
    let zero = _mm256_setzero_ps();
    let ge = |part: &[f32]| -> u64 {
        // SAFETY: `part` holds 8 floats (callers pass `chunks_exact(8)` parts).
        let v = unsafe { _mm256_loadu_ps(part.as_ptr()) };
        u64::from(_mm256_movemask_ps(_mm256_cmp_ps::<_CMP_GE_OQ>(v, zero)) as u8)
    };
    for (px, o) in x.chunks_exact(c).zip(out.chunks_exact_mut(words)) {
        for (chunk, word) in px.chunks(64).zip(o.iter_mut()) {
            let parts = chunk.chunks_exact(8);
            let tail = parts.remainder();
            let mut bits = 0u64;
            let mut k = 0;
            for part in parts {
                bits |= ge(part) << k;
                k += 8;
            }
            for (b, &v) in tail.iter().enumerate() {
                bits |= u64::from(v >= 0.0) << (k + b);
            }
            *word = bits;
        }
    }
}

pub fn avx2(src: &[u64], f: Fields, weights: &[u64], cout_pad: usize, pops: &mut [u32]) {
    assert!(has_avx2(), "AVX2 not available");
    // SAFETY: feature checked just above; bounds asserted by the caller.
    unsafe { avx2_impl(src, f, weights, cout_pad, pops) }
}

#[target_feature(enable = "avx2")]
unsafe fn avx2_impl(src: &[u64], f: Fields, weights: &[u64], cout_pad: usize, pops: &mut [u32]) {
    assert!(
        weights.len() >= f.segs * f.seg_len * cout_pad,
        "avx2: weights"
    );
    for (i, pop) in pops.chunks_exact_mut(cout_pad).take(f.n).enumerate() {
        let mut co = 0;
        // 16 channels a pass (four registers), then 8: one broadcast of each input word
        // serves four weight registers.
        while co + 16 <= cout_pad {
            // SAFETY: AVX2 is enabled here; co + 16 <= cout_pad (above), weights asserted.
            unsafe { avx2_block::<4>(src, f, i, weights, cout_pad, co, pop) };
            co += 16;
        }
        while co + 8 <= cout_pad {
            // SAFETY: as above, co + 8 <= cout_pad.
            unsafe { avx2_block::<2>(src, f, i, weights, cout_pad, co, pop) };
            co += 8;
        }
    }
}

/// Pixel `i`'s counts for channels `co..co + 4 R`, stored into `pop` (see [`avx2_sums`]).
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn avx2_block<const R: usize>(
    src: &[u64],
    f: Fields,
    i: usize,
    weights: &[u64],
    cout_pad: usize,
    co: usize,
    pop: &mut [u32],
) {
    // SAFETY: this function's feature; the bounds are the caller's.
    let sums = unsafe { avx2_sums::<R>(src, f, i, weights, cout_pad, co) };
    for (r, s) in sums.iter().enumerate() {
        let mut lanes = [0u64; 4];
        // SAFETY: `lanes` is 32 bytes.
        unsafe { _mm256_storeu_si256(lanes.as_mut_ptr().cast(), *s) };
        for (l, p) in lanes.iter().zip(&mut pop[co + 4 * r..co + 4 * r + 4]) {
            *p = *l as u32;
        }
    }
}

/// Pixel `i`'s counts for channels `co..co + 4 R` as `R` registers of four 64-bit sums:
/// the nibble-lookup popcount of each input word XOR the weights, summed in bytes and
/// flushed to the 64-bit sums every 31 words (a byte grows by at most 8 a word). Weights
/// `[j][stride]`. Needs `co + 4 R <= stride` and `weights.len() >= segs * seg_len *
/// stride`.
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn avx2_sums<const R: usize>(
    src: &[u64],
    f: Fields,
    i: usize,
    weights: &[u64],
    stride: usize,
    co: usize,
) -> [__m256i; R] {
    let lut = _mm256_setr_epi8(
        0, 1, 1, 2, 1, 2, 2, 3, 1, 2, 2, 3, 2, 3, 3, 4, 0, 1, 1, 2, 1, 2, 2, 3, 1, 2, 2, 3, 2, 3,
        3, 4,
    );
    let low = _mm256_set1_epi8(0x0f);
    let zero = _mm256_setzero_si256();
    let w = weights.as_ptr();
    let mut acc = [zero; R];
    let mut bytes = [zero; R];
    let mut pending = 0;
    let mut row = co;
    for s in 0..f.segs {
        let seg = &src[i * f.px_stride + s * f.seg_stride..][..f.seg_len];
        for &word in seg {
            let a = _mm256_set1_epi64x(word as i64);
            for (r, b) in bytes.iter_mut().enumerate() {
                // SAFETY: row + 4 r + 4 <= (segs * seg_len - 1) * stride + co + 4 R
                // <= segs * seg_len * stride <= weights.len().
                let v = unsafe { _mm256_loadu_si256(w.add(row + 4 * r).cast()) };
                let x = _mm256_xor_si256(a, v);
                let lo = _mm256_shuffle_epi8(lut, _mm256_and_si256(x, low));
                let hi = _mm256_shuffle_epi8(lut, _mm256_and_si256(_mm256_srli_epi16(x, 4), low));
                *b = _mm256_add_epi8(*b, _mm256_add_epi8(lo, hi));
            }
            row += stride;
            pending += 1;
            if pending == 31 {
                for (a, b) in acc.iter_mut().zip(bytes.iter_mut()) {
                    *a = _mm256_add_epi64(*a, _mm256_sad_epu8(*b, zero));
                    *b = zero;
                }
                pending = 0;
            }
        }
    }
    for (a, b) in acc.iter_mut().zip(&bytes) {
        *a = _mm256_add_epi64(*a, _mm256_sad_epu8(*b, zero));
    }
    acc
}

/// Two registers of four 64-bit sums (channels 0-3, 4-7) as one of eight i32.
#[target_feature(enable = "avx2")]
#[inline]
fn narrow_avx2(a: __m256i, b: __m256i) -> __m256i {
    let even = _mm256_setr_epi32(0, 2, 4, 6, 1, 3, 5, 7);
    let (a, b) = (
        _mm256_permutevar8x32_epi32(a, even),
        _mm256_permutevar8x32_epi32(b, even),
    );
    _mm256_permute2x128_si256::<0x20>(a, b)
}

pub fn fused_threshold_avx2(
    src: &[u64],
    f: Fields,
    layer: FusedLayer,
    limits: &[i32],
    flips: &[u64],
    out: &mut [u64],
) {
    assert!(has_avx2(), "AVX2 not available");
    // SAFETY: feature checked just above; bounds asserted by the caller.
    unsafe { fused_threshold_avx2_impl(src, f, layer, limits, flips, out) }
}

/// The AVX-512 fused threshold kernel on AVX2, 16 channels a pass: each pixel's counts
/// stay in registers and become its output bits (`pop <= limit`, then the flips).
#[target_feature(enable = "avx2")]
unsafe fn fused_threshold_avx2_impl(
    src: &[u64],
    f: Fields,
    layer: FusedLayer,
    limits: &[i32],
    flips: &[u64],
    out: &mut [u64],
) {
    let cout = layer.cout;
    let words = cout.div_ceil(64);
    for (i, (&pat, px)) in layer
        .patterns
        .iter()
        .zip(out.chunks_exact_mut(words))
        .enumerate()
    {
        let lim = &limits[usize::from(pat) * cout..][..cout];
        let mut bits = [0u64; 2];
        for co in (0..cout).step_by(16) {
            // SAFETY: this function's feature; co + 16 <= cout, weights checked by the
            // caller (`kw * cout` words).
            let s = unsafe { avx2_sums::<4>(src, f, i, layer.weights, cout, co) };
            for (h, pair) in s.chunks_exact(2).enumerate() {
                let p = narrow_avx2(pair[0], pair[1]);
                let k = co + 8 * h;
                // SAFETY: k + 8 <= cout = lim.len().
                let l = unsafe { _mm256_loadu_si256(lim.as_ptr().add(k).cast()) };
                // pop fits in i31, so a signed compare is exact; the bit is pop <= limit.
                let over = _mm256_movemask_ps(_mm256_castsi256_ps(_mm256_cmpgt_epi32(p, l)));
                bits[k / 64] |= u64::from(!over as u8) << (k % 64);
            }
        }
        for ((word, &b), &flip) in px.iter_mut().zip(&bits).zip(flips) {
            *word = b ^ flip;
        }
    }
}

pub fn fused_affine_avx2(
    src: &[u64],
    f: Fields,
    layer: FusedLayer,
    affine: (&[i32], &[f32], &[f32]),
    residual: Option<&[f32]>,
    out: &mut [f32],
) {
    assert!(has_avx2(), "AVX2 not available");
    // SAFETY: feature checked just above; bounds asserted by the caller.
    unsafe { fused_affine_avx2_impl(src, f, layer, affine, residual, out) }
}

/// The AVX-512 fused affine kernel on AVX2, 16 channels a pass: `scale * (offset - 2 pop)
/// + bias` (multiply, then add: no FMA, as the scalar expression), then the residual.
#[target_feature(enable = "avx2")]
unsafe fn fused_affine_avx2_impl(
    src: &[u64],
    f: Fields,
    layer: FusedLayer,
    (offsets, scale, bias): (&[i32], &[f32], &[f32]),
    residual: Option<&[f32]>,
    out: &mut [f32],
) {
    let cout = layer.cout;
    assert!(
        scale.len() >= cout && bias.len() >= cout,
        "fused affine: constants"
    );
    for (i, &pat) in layer.patterns.iter().enumerate() {
        let off = &offsets[usize::from(pat) * cout..][..cout];
        let dst = &mut out[i * cout..(i + 1) * cout];
        let res = residual.map(|r| &r[i * cout..(i + 1) * cout]);
        for co in (0..cout).step_by(16) {
            // SAFETY: as in `fused_threshold_avx2_impl`.
            let s = unsafe { avx2_sums::<4>(src, f, i, layer.weights, cout, co) };
            for (h, pair) in s.chunks_exact(2).enumerate() {
                let p = narrow_avx2(pair[0], pair[1]);
                let k = co + 8 * h;
                // SAFETY: k + 8 <= cout, the length of every slice read or written.
                unsafe {
                    let o = _mm256_loadu_si256(off.as_ptr().add(k).cast());
                    let acc = _mm256_sub_epi32(o, _mm256_add_epi32(p, p));
                    let sc = _mm256_loadu_ps(scale.as_ptr().add(k));
                    let bi = _mm256_loadu_ps(bias.as_ptr().add(k));
                    let mut v = _mm256_add_ps(_mm256_mul_ps(sc, _mm256_cvtepi32_ps(acc)), bi);
                    if let Some(r) = res {
                        v = _mm256_add_ps(v, _mm256_loadu_ps(r.as_ptr().add(k)));
                    }
                    _mm256_storeu_ps(dst.as_mut_ptr().add(k), v);
                }
            }
        }
    }
}
