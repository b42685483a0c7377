//! The AVX-512 kernels (AVX-512F, and VPOPCNTDQ for the popcounts).

use std::arch::x86_64::*;

use super::super::{Fields, FusedLayer, RowEpilogue};
use super::{has_avx512_popcnt, has_avx512f};

pub fn transpose16_avx512(src: &[f32], cols: usize, dst: &mut [f32]) {
    assert!(has_avx512f(), "AVX-512F not available");
    // SAFETY: feature checked just above; sizes asserted by the caller.
    unsafe { transpose16_avx512_impl(src, cols, dst) }
}

#[target_feature(enable = "avx512f")]
unsafe fn transpose16_avx512_impl(src: &[f32], cols: usize, dst: &mut [f32]) {
    let c = cols as i32;
    let offsets = _mm512_setr_epi32(
        0,
        c,
        2 * c,
        3 * c,
        4 * c,
        5 * c,
        6 * c,
        7 * c,
        8 * c,
        9 * c,
        10 * c,
        11 * c,
        12 * c,
        13 * c,
        14 * c,
        15 * c,
    );
    for (j, d) in dst.chunks_exact_mut(16).take(cols).enumerate() {
        // SAFETY: lane i reads src[j + i cols] < 16 cols <= src.len().
        unsafe {
            let v = _mm512_i32gather_ps::<4>(offsets, src.as_ptr().add(j));
            _mm512_storeu_ps(d.as_mut_ptr(), v);
        }
    }
}

pub fn threshold_avx512(pop: &[u32], lim: &[i32], flips: &[u64], out: &mut [u64]) {
    assert!(has_avx512f(), "AVX-512F not available");
    // SAFETY: feature checked just above; bounds asserted by the caller.
    unsafe { threshold_avx512_impl(pop, lim, flips, out) }
}

pub fn affine_row_avx512(
    e: RowEpilogue,
    offsets: &[i32],
    scale: &[f32],
    bias: &[f32],
    residual: Option<&[f32]>,
    out: &mut [f32],
) {
    assert!(has_avx512f(), "AVX-512F not available");
    // SAFETY: feature checked just above; bounds asserted by the caller.
    unsafe { affine_row_avx512_impl(e, offsets, scale, bias, residual, out) }
}

/// With whole registers of channels (`cout` a multiple of 16), one register of 16
/// channels at a time: `off - 2 pop` in i32, converted, times scale, plus bias, plus
/// the residual, each a separate rounding as in the portable code; otherwise the
/// portable code compiled for AVX-512F.
#[target_feature(enable = "avx512f")]
unsafe fn affine_row_avx512_impl(
    e: RowEpilogue,
    offsets: &[i32],
    scale: &[f32],
    bias: &[f32],
    residual: Option<&[f32]>,
    out: &mut [f32],
) {
    let (cp, cout) = (e.cout_pad, e.cout);
    if !cout.is_multiple_of(16) {
        super::super::affine_row_portable(e, offsets, scale, bias, residual, out);
        return;
    }
    for (ox, &pat) in e.patterns.iter().enumerate() {
        let pat = usize::from(pat);
        let off = &offsets[pat * cp..pat * cp + cout];
        let pop = &e.pops[ox * cp..ox * cp + cout];
        let dst = &mut out[ox * cout..(ox + 1) * cout];
        let res = residual.map(|r| &r[ox * cout..(ox + 1) * cout]);
        for k in (0..cout).step_by(16) {
            // SAFETY: k + 16 <= cout, the length of every slice read or written.
            unsafe {
                let o = _mm512_loadu_si512(off.as_ptr().add(k).cast());
                let p = _mm512_loadu_si512(pop.as_ptr().add(k).cast());
                let acc = _mm512_sub_epi32(o, _mm512_add_epi32(p, p));
                let sc = _mm512_loadu_ps(scale.as_ptr().add(k));
                let bi = _mm512_loadu_ps(bias.as_ptr().add(k));
                let mut v = _mm512_add_ps(_mm512_mul_ps(sc, _mm512_cvtepi32_ps(acc)), bi);
                if let Some(r) = res {
                    v = _mm512_add_ps(v, _mm512_loadu_ps(r.as_ptr().add(k)));
                }
                _mm512_storeu_ps(dst.as_mut_ptr().add(k), v);
            }
        }
    }
}

#[inline]
#[target_feature(enable = "avx512f")]
unsafe fn threshold_avx512_impl(pop: &[u32], lim: &[i32], flips: &[u64], out: &mut [u64]) {
    for (((p, l), &f), word) in pop.chunks(64).zip(lim.chunks(64)).zip(flips).zip(out) {
        let mut bits = 0u64;
        for (k, (p, l)) in p.chunks(16).zip(l.chunks(16)).enumerate() {
            let lanes: u16 = if p.len() == 16 {
                u16::MAX
            } else {
                (1 << p.len()) - 1
            };
            // SAFETY: the mask limits both loads to the `p.len()` valid lanes.
            let (pv, lv) = unsafe {
                (
                    _mm512_maskz_loadu_epi32(lanes, p.as_ptr().cast()),
                    _mm512_maskz_loadu_epi32(lanes, l.as_ptr()),
                )
            };
            // pop fits in i31 (at most 9 * 2304 bits), so a signed compare is exact.
            let le = _mm512_cmple_epi32_mask(pv, lv) & lanes;
            bits |= u64::from(le) << (16 * k);
        }
        *word = bits ^ f;
    }
}

pub fn pack_avx512(x: &[f32], c: usize, words: usize, out: &mut [u64]) {
    assert!(has_avx512f(), "AVX-512F not available");
    // SAFETY: feature checked just above; bounds asserted by the caller.
    unsafe { pack_avx512_impl(x, c, words, out) }
}

#[target_feature(enable = "avx512f")]
unsafe fn pack_avx512_impl(x: &[f32], c: usize, words: usize, out: &mut [u64]) {
    let zero = _mm512_setzero_ps();
    if c == 16 {
        // One register per pixel, no lane masks (the 16-channel stage, 1200 pixels).
        for (px, o) in x.chunks_exact(16).zip(out.iter_mut()) {
            // SAFETY: `px` holds 16 floats.
            let v = unsafe { _mm512_loadu_ps(px.as_ptr()) };
            *o = u64::from(_mm512_cmp_ps_mask::<_CMP_GE_OQ>(v, zero));
        }
        return;
    }
    for (px, o) in x.chunks_exact(c).zip(out.chunks_exact_mut(words)) {
        for (chunk, word) in px.chunks(64).zip(o.iter_mut()) {
            let mut bits = 0u64;
            for (k, part) in chunk.chunks(16).enumerate() {
                let lanes: u16 = if part.len() == 16 {
                    u16::MAX
                } else {
                    (1 << part.len()) - 1
                };
                // SAFETY: the mask limits the load to the `part.len()` valid floats.
                let v = unsafe { _mm512_maskz_loadu_ps(lanes, part.as_ptr()) };
                let ge = _mm512_cmp_ps_mask::<_CMP_GE_OQ>(v, zero) & lanes;
                bits |= u64::from(ge) << (16 * k);
            }
            *word = bits;
        }
    }
}

pub fn avx512(src: &[u64], f: Fields, weights: &[u64], cout_pad: usize, pops: &mut [u32]) {
    assert!(has_avx512_popcnt(), "AVX-512 VPOPCNTDQ not available");
    // SAFETY: features checked just above; bounds asserted by the caller.
    unsafe { avx512_impl(src, f, weights, cout_pad, pops) }
}

#[target_feature(enable = "avx512f,avx512vpopcntdq")]
unsafe fn avx512_impl(src: &[u64], f: Fields, weights: &[u64], cout_pad: usize, pops: &mut [u32]) {
    let w = weights.as_ptr();
    for (i, pop) in pops.chunks_exact_mut(cout_pad).take(f.n).enumerate() {
        let mut co = 0;
        while co < cout_pad {
            // Up to 4 registers of 8 channels each per pass.
            let regs = ((cout_pad - co) / 8).min(4);
            let mut acc = [_mm512_setzero_si512(); 4];
            for s in 0..f.segs {
                let seg = &src[i * f.px_stride + s * f.seg_stride..][..f.seg_len];
                for (jj, &a) in seg.iter().enumerate() {
                    let a = _mm512_set1_epi64(a as i64);
                    let row = (s * f.seg_len + jj) * cout_pad + co;
                    for (r, acc) in acc.iter_mut().enumerate().take(regs) {
                        // SAFETY: row + 8 r + 8 <= kw * cout_pad <= weights.len().
                        let v = unsafe { _mm512_loadu_si512(w.add(row + 8 * r).cast()) };
                        *acc = _mm512_add_epi64(*acc, _mm512_popcnt_epi64(_mm512_xor_si512(a, v)));
                    }
                }
            }
            for (r, acc) in acc.iter().enumerate().take(regs) {
                // SAFETY: co + 8 r + 8 <= cout_pad = pop.len().
                unsafe {
                    _mm256_storeu_si256(
                        pop.as_mut_ptr().add(co + 8 * r).cast(),
                        _mm512_cvtepi64_epi32(*acc),
                    );
                }
            }
            co += 8 * regs;
        }
    }
}

/// `$kernel::<R>(args)` with `R = cout / 8` registers of 8 channels: the fused kernels'
/// 16, 32, 64 or 128 channels.
macro_rules! by_registers {
    ($cout:expr, $kernel:ident($($arg:expr),*)) => {
        match $cout {
            16 => $kernel::<2>($($arg),*),
            32 => $kernel::<4>($($arg),*),
            64 => $kernel::<8>($($arg),*),
            128 => $kernel::<16>($($arg),*),
            _ => unreachable!("fused kernels take 16, 32, 64 or 128 channels"),
        }
    };
}

pub fn fused_threshold_avx512(
    src: &[u64],
    f: Fields,
    layer: FusedLayer,
    limits: &[i32],
    flips: &[u64],
    out: &mut [u64],
) {
    assert!(has_avx512_popcnt(), "AVX-512 VPOPCNTDQ not available");
    // SAFETY: features checked just above; bounds asserted by the caller.
    unsafe {
        by_registers!(
            layer.cout,
            fused_threshold_impl(src, f, layer, limits, flips, out)
        )
    }
}

pub fn fused_affine_avx512(
    src: &[u64],
    f: Fields,
    layer: FusedLayer,
    affine: (&[i32], &[f32], &[f32]),
    residual: Option<&[f32]>,
    out: &mut [f32],
) {
    assert!(has_avx512_popcnt(), "AVX-512 VPOPCNTDQ not available");
    // SAFETY: features checked just above; bounds asserted by the caller.
    unsafe {
        by_registers!(
            layer.cout,
            fused_affine_impl(src, f, layer, affine, residual, out)
        )
    }
}

/// The popcounts of pixel `i`'s field against `R` registers of 8 channels (R even, at
/// most 16), as 32-bit counts, 16 channels per register (the first `R / 2`).
#[inline]
#[target_feature(enable = "avx512f,avx512vpopcntdq")]
unsafe fn field_pops<const R: usize>(
    src: &[u64],
    f: Fields,
    weights: &[u64],
    i: usize,
) -> [__m512i; 8] {
    let cout = 8 * R;
    let w = weights.as_ptr();
    let mut acc = [_mm512_setzero_si512(); R];
    for s in 0..f.segs {
        let seg = &src[i * f.px_stride + s * f.seg_stride..][..f.seg_len];
        for (jj, &a) in seg.iter().enumerate() {
            let a = _mm512_set1_epi64(a as i64);
            let row = (s * f.seg_len + jj) * cout;
            for (r, acc) in acc.iter_mut().enumerate() {
                // SAFETY: row + 8 r + 8 <= kw * cout <= weights.len() (checked).
                let v = unsafe { _mm512_loadu_si512(w.add(row + 8 * r).cast()) };
                *acc = _mm512_add_epi64(*acc, _mm512_popcnt_epi64(_mm512_xor_si512(a, v)));
            }
        }
    }
    let mut pops = [_mm512_setzero_si512(); 8];
    for (q, p) in pops.iter_mut().enumerate().take(R / 2) {
        let lo = _mm512_cvtepi64_epi32(acc[2 * q]);
        let hi = _mm512_cvtepi64_epi32(acc[2 * q + 1]);
        *p = _mm512_inserti64x4::<1>(_mm512_castsi256_si512(lo), hi);
    }
    pops
}

#[target_feature(enable = "avx512f,avx512vpopcntdq")]
unsafe fn fused_threshold_impl<const R: usize>(
    src: &[u64],
    f: Fields,
    layer: FusedLayer,
    limits: &[i32],
    flips: &[u64],
    out: &mut [u64],
) {
    let cout = 8 * R;
    let words = cout.div_ceil(64);
    for (i, (&pat, px)) in layer
        .patterns
        .iter()
        .zip(out.chunks_exact_mut(words))
        .enumerate()
    {
        // SAFETY: this function's features; bounds checked by the caller.
        let pops = unsafe { field_pops::<R>(src, f, layer.weights, i) };
        let lim = &limits[usize::from(pat) * cout..][..cout];
        let mut bits = [0u64; 2];
        for (q, p) in pops.iter().enumerate().take(R / 2) {
            // SAFETY: 16 q + 16 <= cout = lim.len().
            let l = unsafe { _mm512_loadu_si512(lim.as_ptr().add(16 * q).cast()) };
            // pop fits in i31, so a signed compare is exact.
            bits[q / 4] |= u64::from(_mm512_cmple_epi32_mask(*p, l)) << (16 * (q % 4));
        }
        for ((word, &b), &flip) in px.iter_mut().zip(&bits).zip(flips) {
            *word = b ^ flip;
        }
    }
}

#[target_feature(enable = "avx512f,avx512vpopcntdq")]
unsafe fn fused_affine_impl<const R: usize>(
    src: &[u64],
    f: Fields,
    layer: FusedLayer,
    (offsets, scale, bias): (&[i32], &[f32], &[f32]),
    residual: Option<&[f32]>,
    out: &mut [f32],
) {
    let cout = 8 * R;
    for (i, &pat) in layer.patterns.iter().enumerate() {
        // SAFETY: this function's features; bounds checked by the caller.
        let pops = unsafe { field_pops::<R>(src, f, layer.weights, i) };
        let off = &offsets[usize::from(pat) * cout..][..cout];
        let dst = &mut out[i * cout..(i + 1) * cout];
        let res = residual.map(|r| &r[i * cout..(i + 1) * cout]);
        for (q, p) in pops.iter().enumerate().take(R / 2) {
            let k = 16 * q;
            // SAFETY: k + 16 <= cout, the length of every slice read or written.
            unsafe {
                let o = _mm512_loadu_si512(off.as_ptr().add(k).cast());
                let acc = _mm512_sub_epi32(o, _mm512_add_epi32(*p, *p));
                let sc = _mm512_loadu_ps(scale.as_ptr().add(k));
                let bi = _mm512_loadu_ps(bias.as_ptr().add(k));
                let mut v = _mm512_add_ps(_mm512_mul_ps(sc, _mm512_cvtepi32_ps(acc)), bi);
                if let Some(r) = res {
                    v = _mm512_add_ps(v, _mm512_loadu_ps(r.as_ptr().add(k)));
                }
                _mm512_storeu_ps(dst.as_mut_ptr().add(k), v);
            }
        }
    }
}
