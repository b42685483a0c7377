//! XNOR-popcount kernels with runtime CPU dispatch.
//!
//! One kernel: for one output pixel, `pop[co] = sum_j popcount(patch[j] ^ w[j][co])` over
//! the `kw` 64-bit words of the pixel's bit-packed receptive field, for every output
//! channel `co` (weights stored `[j][co]`, `cout_pad` a multiple of 8, so that the vector
//! paths load 8 (AVX-512) or 4 (AVX2) output channels per register). Three paths:
//! - [`KernelPath::Avx512`]: `vpxorq` + `vpopcntq` (`_mm512_popcnt_epi64`, AVX-512
//!   VPOPCNTDQ), 32 output channels per pass.
//! - [`KernelPath::Avx2`]: nibble-lookup popcount (`vpshufb` on a 16-entry table, summed
//!   with `vpsadbw`).
//! - [`KernelPath::Scalar`]: `u64::count_ones`, portable.
//!
//! All three compute the same integers; `tests/segnet_engine.rs` checks each path that
//! the CPU has against the plain reference. Two helpers around the kernel, packing signs
//! ([`pack_signs_row`]) and turning popcounts into output bits ([`threshold_bits`]), use
//! AVX-512F whenever the CPU has it, whatever the path; their versions give identical bits
//! (unit tests below), so the path choice changes speed only.
// Unsafe code is confined to this file. Invariants: (1) a `#[target_feature]` function is
// only called after `KernelPath::is_available` saw the feature at run time
// (`is_x86_feature_detected!`), which `Engine::new` enforces and `xor_popcount` re-checks
// with a debug assertion; (2) every unaligned load/store stays inside slices whose lengths
// are asserted at the top of `xor_popcount` (`weights.len() >= kw * cout_pad`,
// `pop.len() >= cout_pad`, `cout_pad % 8 == 0`).
#![allow(unsafe_code)]

/// Which popcount implementation runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum KernelPath {
    /// Portable `count_ones`.
    Scalar,
    /// AVX2 nibble-lookup popcount.
    Avx2,
    /// AVX-512 VPOPCNTDQ.
    Avx512,
}

impl KernelPath {
    /// All paths, fastest first.
    pub const ALL: [KernelPath; 3] = [KernelPath::Avx512, KernelPath::Avx2, KernelPath::Scalar];

    /// Whether this CPU can run the path (detected at run time).
    pub fn is_available(self) -> bool {
        match self {
            KernelPath::Scalar => true,
            KernelPath::Avx2 => x86::has_avx2(),
            KernelPath::Avx512 => x86::has_avx512_popcnt(),
        }
    }

    /// The fastest available path.
    pub fn detect() -> Self {
        Self::ALL
            .into_iter()
            .find(|p| p.is_available())
            .unwrap_or(KernelPath::Scalar)
    }

    /// A short name (`avx512`, `avx2`, `scalar`).
    pub fn name(self) -> &'static str {
        match self {
            KernelPath::Scalar => "scalar",
            KernelPath::Avx2 => "avx2",
            KernelPath::Avx512 => "avx512",
        }
    }
}

/// `pop[co] = sum_{j < kw} popcount(patch[j] ^ weights[j * cout_pad + co])` for
/// `co < cout_pad` (see the module docs). `path` must be available.
pub fn xor_popcount(
    path: KernelPath,
    patch: &[u64],
    weights: &[u64],
    cout_pad: usize,
    pop: &mut [u32],
) {
    let f = Fields {
        n: 1,
        px_stride: 0,
        segs: 1,
        seg_stride: 0,
        seg_len: patch.len(),
    };
    xor_popcount_fields(path, patch, f, weights, cout_pad, pop);
}

/// Where the receptive fields of a row of output pixels lie in a bordered bit map: pixel
/// `i` reads `segs` segments of `seg_len` words, segment `s` starting at
/// `i * px_stride + s * seg_stride`; word `jj` of segment `s` meets weight row
/// `s * seg_len + jj` (for a k x k conv: one segment per kernel row, `k * words` long).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Fields {
    /// Pixels in the row.
    pub n: usize,
    /// Words between consecutive pixels' fields (stride times words per pixel).
    pub px_stride: usize,
    /// Segments per field (kernel rows).
    pub segs: usize,
    /// Words between segments (one bordered image row).
    pub seg_stride: usize,
    /// Words per segment.
    pub seg_len: usize,
}

/// [`xor_popcount`] for a row of pixels whose fields are read in place (see [`Fields`]):
/// `pops` gets `f.n` rows of `cout_pad` counts. One dispatch for the whole row.
pub fn xor_popcount_fields(
    path: KernelPath,
    src: &[u64],
    f: Fields,
    weights: &[u64],
    cout_pad: usize,
    pops: &mut [u32],
) {
    if f.n == 0 {
        return;
    }
    let kw = f.segs * f.seg_len;
    assert!(
        (f.n - 1) * f.px_stride + (f.segs.max(1) - 1) * f.seg_stride + f.seg_len <= src.len(),
        "fields outside the source"
    );
    assert!(
        cout_pad.is_multiple_of(8),
        "cout_pad must be a multiple of 8"
    );
    assert!(weights.len() >= kw * cout_pad, "weights too short");
    assert!(pops.len() >= f.n * cout_pad, "pops too short");
    debug_assert!(path.is_available(), "kernel path {path:?} not available");
    match path {
        KernelPath::Scalar => scalar_fields(src, f, weights, cout_pad, pops),
        KernelPath::Avx2 => x86::avx2(src, f, weights, cout_pad, pops),
        KernelPath::Avx512 => x86::avx512(src, f, weights, cout_pad, pops),
    }
}

/// Packs one image row of pixel-major floats (`x`: `n` pixels of `c` values) into sign bits,
/// `words` per pixel (`out`: `n * words`), bit 1 where the value is `>= 0` (NaN gives 0).
/// AVX-512F when available (one compare per 16 channels), portable otherwise; the bits are
/// the same either way.
pub fn pack_signs_row(x: &[f32], c: usize, words: usize, out: &mut [u64]) {
    assert!(c > 0 && words == c.div_ceil(64), "pack: words per pixel");
    assert!(x.len().is_multiple_of(c), "pack: whole pixels");
    let n = x.len() / c;
    assert!(out.len() >= n * words, "pack: output row");
    if x86::has_avx512f() {
        x86::pack_avx512(x, c, words, out);
    } else {
        pack_scalar(x, c, words, out);
    }
}

/// Output bits of one pixel: bit `co % 64` of `out[co / 64]` is
/// `(pop[co] <= lim[co]) != flip`, with `flips` holding the flip bits per word.
/// AVX-512F when available (one compare per 16 channels), portable otherwise.
pub fn threshold_bits(pop: &[u32], lim: &[i32], flips: &[u64], out: &mut [u64]) {
    let cout = pop.len();
    assert!(
        lim.len() == cout && out.len() == cout.div_ceil(64),
        "threshold: sizes"
    );
    assert!(flips.len() >= out.len(), "threshold: flips");
    if x86::has_avx512f() {
        x86::threshold_avx512(pop, lim, flips, out);
    } else {
        threshold_scalar(pop, lim, flips, out);
    }
}

/// Where a row of output pixels finds its epilogue constants: pixel `ox` has the
/// popcounts `pops[ox * cout_pad..][..cout]` and the border pattern `patterns[ox]`, whose
/// per-channel constants are `table[pattern * cout_pad..][..cout]`.
#[derive(Clone, Copy, Debug)]
pub struct RowEpilogue<'a> {
    /// `patterns.len() * cout_pad` popcounts, pixel by pixel.
    pub pops: &'a [u32],
    /// Padded channels per pixel in `pops` and `table` (a multiple of 8).
    pub cout_pad: usize,
    /// Output channels.
    pub cout: usize,
    /// The border pattern of each pixel of the row.
    pub patterns: &'a [u16],
}

impl RowEpilogue<'_> {
    fn check(&self, table: &[i32]) {
        let max_pattern = self.patterns.iter().copied().max().map_or(0, usize::from);
        assert!(self.cout <= self.cout_pad, "epilogue: channels");
        assert!(
            self.pops.len() >= self.patterns.len() * self.cout_pad,
            "epilogue: popcounts"
        );
        assert!(
            self.patterns.is_empty() || table.len() >= (max_pattern + 1) * self.cout_pad,
            "epilogue: pattern table"
        );
    }
}

/// [`threshold_bits`] for every pixel of a row: pixel `ox` gets `out[ox * words..][..words]`
/// (`words = ceil(cout / 64)`) from its popcounts and its pattern's `limits`. (Layers of 16
/// to 128 channels on the AVX-512 path use [`fused_threshold_row`] instead.)
pub fn threshold_row(e: RowEpilogue, limits: &[i32], flips: &[u64], out: &mut [u64]) {
    e.check(limits);
    let (cp, cout, words) = (e.cout_pad, e.cout, e.cout.div_ceil(64));
    assert!(flips.len() >= words, "threshold: flips");
    assert!(
        out.len() >= e.patterns.len() * words,
        "threshold: output row"
    );
    for (ox, &pat) in e.patterns.iter().enumerate() {
        let pat = usize::from(pat);
        threshold_bits(
            &e.pops[ox * cp..ox * cp + cout],
            &limits[pat * cp..pat * cp + cout],
            &flips[..words],
            &mut out[ox * words..(ox + 1) * words],
        );
    }
}

/// The f32 epilogue of a row, pixel-major: `out[ox * cout + i] = scale[i] * (offset - 2
/// pop) as f32 + bias[i]`, plus `residual[ox * cout + i]` when given, added after (the
/// bits of [`affine`](super::bits::affine) followed by a separate residual addition).
/// Compiled for AVX-512F where the CPU has it; the same expression in every lane.
pub fn affine_row(
    e: RowEpilogue,
    offsets: &[i32],
    scale: &[f32],
    bias: &[f32],
    residual: Option<&[f32]>,
    out: &mut [f32],
) {
    e.check(offsets);
    let n = e.patterns.len() * e.cout;
    assert!(
        scale.len() >= e.cout && bias.len() >= e.cout,
        "affine: constants"
    );
    assert!(out.len() >= n, "affine: output row");
    assert!(
        residual.is_none_or(|r| r.len() >= n),
        "affine: residual row"
    );
    if x86::has_avx512f() {
        x86::affine_row_avx512(e, offsets, scale, bias, residual, out);
    } else {
        affine_row_portable(e, offsets, scale, bias, residual, out);
    }
}

#[inline]
fn affine_row_portable(
    e: RowEpilogue,
    offsets: &[i32],
    scale: &[f32],
    bias: &[f32],
    residual: Option<&[f32]>,
    out: &mut [f32],
) {
    let (cp, cout) = (e.cout_pad, e.cout);
    let (scale, bias) = (&scale[..cout], &bias[..cout]);
    for (ox, &pat) in e.patterns.iter().enumerate() {
        let pat = usize::from(pat);
        let off = &offsets[pat * cp..pat * cp + cout];
        let pop = &e.pops[ox * cp..ox * cp + cout];
        let dst = &mut out[ox * cout..(ox + 1) * cout];
        for i in 0..cout {
            dst[i] = super::bits::affine(off[i] - 2 * pop[i] as i32, scale[i], bias[i]);
        }
        if let Some(r) = residual {
            for (d, &r) in dst.iter_mut().zip(&r[ox * cout..(ox + 1) * cout]) {
                *d += r;
            }
        }
    }
}

/// A binary layer's weights and one output row's border patterns, for the fused kernels
/// ([`fused_threshold_row`], [`fused_affine_row`]): `cout` output channels, which is also
/// the padded count (16, 32, 64 or 128), weights `[j][cout]`.
#[derive(Clone, Copy, Debug)]
pub struct FusedLayer<'a> {
    /// `kw * cout` weight words (`kw = segs * seg_len` of the fields).
    pub weights: &'a [u64],
    /// Output channels (= the padded count).
    pub cout: usize,
    /// The border pattern of each pixel of the row.
    pub patterns: &'a [u16],
}

/// Whether the fused kernels take a layer of `cout` output channels padded to
/// `cout_pad` on `path`: AVX-512 with 16, 32, 64 or 128 channels, no padding.
fn fused_fits(path: KernelPath, cout: usize, cout_pad: usize) -> bool {
    path == KernelPath::Avx512 && cout == cout_pad && matches!(cout, 16 | 32 | 64 | 128)
}

fn check_fused(src: &[u64], f: Fields, l: &FusedLayer, table: &[i32]) {
    let kw = f.segs * f.seg_len;
    assert!(f.n == l.patterns.len(), "fused: one pattern per pixel");
    assert!(
        f.n == 0
            || (f.n - 1) * f.px_stride + (f.segs.max(1) - 1) * f.seg_stride + f.seg_len
                <= src.len(),
        "fields outside the source"
    );
    assert!(l.weights.len() >= kw * l.cout, "weights too short");
    let max_pattern = l.patterns.iter().copied().max().map_or(0, usize::from);
    assert!(table.len() >= (max_pattern + 1) * l.cout, "pattern table");
}

/// [`xor_popcount_fields`] and [`threshold_row`] in one pass for a layer of 16 to 128
/// channels (see [`FusedLayer`]): each pixel's popcounts stay in registers and become its
/// output words directly. Returns `false`, doing nothing, where no fused kernel fits
/// (another path, or other channel counts); the bits are those of the two steps.
pub fn fused_threshold_row(
    path: KernelPath,
    src: &[u64],
    f: Fields,
    layer: FusedLayer,
    limits: &[i32],
    flips: &[u64],
    out: &mut [u64],
) -> bool {
    if !fused_fits(path, layer.cout, layer.cout) || !path.is_available() {
        return false;
    }
    check_fused(src, f, &layer, limits);
    let words = layer.cout.div_ceil(64);
    assert!(
        out.len() >= f.n * words && flips.len() >= words,
        "fused: output row"
    );
    x86::fused_threshold_avx512(src, f, layer, limits, &flips[..words], out);
    true
}

/// [`xor_popcount_fields`] and [`affine_row`] in one pass for a layer of 16 to 128
/// channels: `affine` is `(offsets, scale, bias)`. Returns `false`, doing nothing, where no
/// fused kernel fits; the values are those of the two steps.
pub fn fused_affine_row(
    path: KernelPath,
    src: &[u64],
    f: Fields,
    layer: FusedLayer,
    (offsets, scale, bias): (&[i32], &[f32], &[f32]),
    residual: Option<&[f32]>,
    out: &mut [f32],
) -> bool {
    if !fused_fits(path, layer.cout, layer.cout) || !path.is_available() {
        return false;
    }
    check_fused(src, f, &layer, offsets);
    let n = f.n * layer.cout;
    assert!(
        scale.len() >= layer.cout && bias.len() >= layer.cout,
        "affine: constants"
    );
    assert!(out.len() >= n, "affine: output row");
    assert!(
        residual.is_none_or(|r| r.len() >= n),
        "affine: residual row"
    );
    x86::fused_affine_avx512(src, f, layer, (offsets, scale, bias), residual, out);
    true
}

/// [`tanh_fast`] of every element in place, compiled for AVX-512F where the CPU has it
/// (16 lanes instead of the baseline's 4). Each lane evaluates the same expression as
/// [`layers::act::tanh_in_place`](super::super::layers::act::tanh_in_place) (no FMA
/// contraction), so the bits are the same.
pub fn tanh_in_place(v: &mut [f32]) {
    if x86::has_avx512f() {
        x86::tanh_avx512(v);
    } else {
        super::super::layers::act::tanh_in_place(v);
    }
}

/// `a[i] += b[i]`, compiled for AVX-512F where the CPU has it (same bits either way).
pub fn add_in_place(a: &mut [f32], b: &[f32]) {
    if x86::has_avx512f() {
        x86::add_avx512(a, b);
    } else {
        add_portable(a, b);
    }
}

/// `dst[j * 16 + i] = src[i * cols + j]` for a `16 x cols` row-major `src` (16 channels
/// of one row to pixel-major), one AVX-512 gather per pixel where the CPU has it. Returns
/// `false`, doing nothing, without AVX-512F.
pub fn transpose16(src: &[f32], cols: usize, dst: &mut [f32]) -> bool {
    assert!(
        src.len() >= 16 * cols && dst.len() >= 16 * cols,
        "transpose16: sizes"
    );
    assert!(
        16 * cols <= i32::MAX as usize,
        "transpose16: gather offsets"
    );
    if !x86::has_avx512f() {
        return false;
    }
    x86::transpose16_avx512(src, cols, dst);
    true
}

/// One output row of 2x2 max pooling: `out[i] = max(max(top[2i], top[2i+1]),
/// max(bot[2i], bot[2i+1]))` with `f32::max`, in that order (the bits of
/// [`maxpool2_image`](super::super::layers::resample::maxpool2_image)), compiled for
/// AVX-512F where the CPU has it.
pub fn max_pool_pairs(top: &[f32], bot: &[f32], out: &mut [f32]) {
    if x86::has_avx512f() {
        x86::max_pool_pairs_avx512(top, bot, out);
    } else {
        max_pool_pairs_portable(top, bot, out);
    }
}

fn max_pool_pairs_portable(top: &[f32], bot: &[f32], out: &mut [f32]) {
    for ((o, t), b) in out
        .iter_mut()
        .zip(top.chunks_exact(2))
        .zip(bot.chunks_exact(2))
    {
        *o = t[0].max(t[1]).max(b[0].max(b[1]));
    }
}

fn add_portable(a: &mut [f32], b: &[f32]) {
    for (x, y) in a.iter_mut().zip(b) {
        *x += y;
    }
}

fn threshold_scalar(pop: &[u32], lim: &[i32], flips: &[u64], out: &mut [u64]) {
    for (((p, l), &f), word) in pop.chunks(64).zip(lim.chunks(64)).zip(flips).zip(out) {
        let mut bits = 0u64;
        for (b, (&p, &l)) in p.iter().zip(l).enumerate() {
            bits |= u64::from(p as i32 <= l) << b;
        }
        *word = bits ^ f;
    }
}

fn pack_scalar(x: &[f32], c: usize, words: usize, out: &mut [u64]) {
    for (px, o) in x.chunks_exact(c).zip(out.chunks_exact_mut(words)) {
        for (chunk, word) in px.chunks(64).zip(o.iter_mut()) {
            let mut bits = 0u64;
            for (b, &v) in chunk.iter().enumerate() {
                bits |= u64::from(v >= 0.0) << b;
            }
            *word = bits;
        }
    }
}

fn scalar_fields(src: &[u64], f: Fields, weights: &[u64], cout_pad: usize, pops: &mut [u32]) {
    for (i, pop) in pops.chunks_exact_mut(cout_pad).take(f.n).enumerate() {
        pop.fill(0);
        for s in 0..f.segs {
            let seg = &src[i * f.px_stride + s * f.seg_stride..][..f.seg_len];
            for (jj, &a) in seg.iter().enumerate() {
                let j = s * f.seg_len + jj;
                let row = &weights[j * cout_pad..(j + 1) * cout_pad];
                for (p, &w) in pop.iter_mut().zip(row) {
                    *p += (a ^ w).count_ones();
                }
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use std::arch::x86_64::*;

    pub fn has_avx2() -> bool {
        is_x86_feature_detected!("avx2")
    }

    pub fn has_avx512_popcnt() -> bool {
        is_x86_feature_detected!("avx512f") && is_x86_feature_detected!("avx512vpopcntdq")
    }

    use super::{Fields, FusedLayer, RowEpilogue};

    pub fn has_avx512f() -> bool {
        is_x86_feature_detected!("avx512f")
    }

    pub fn tanh_avx512(v: &mut [f32]) {
        assert!(has_avx512f(), "AVX-512F not available");
        // SAFETY: feature checked just above.
        unsafe { tanh_avx512_impl(v) }
    }

    #[target_feature(enable = "avx512f")]
    unsafe fn tanh_avx512_impl(v: &mut [f32]) {
        for x in v {
            *x = super::super::super::layers::act::tanh_fast(*x);
        }
    }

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

    pub fn max_pool_pairs_avx512(top: &[f32], bot: &[f32], out: &mut [f32]) {
        assert!(has_avx512f(), "AVX-512F not available");
        // SAFETY: feature checked just above.
        unsafe { max_pool_pairs_avx512_impl(top, bot, out) }
    }

    #[target_feature(enable = "avx512f")]
    unsafe fn max_pool_pairs_avx512_impl(top: &[f32], bot: &[f32], out: &mut [f32]) {
        super::max_pool_pairs_portable(top, bot, out);
    }

    pub fn add_avx512(a: &mut [f32], b: &[f32]) {
        assert!(has_avx512f(), "AVX-512F not available");
        // SAFETY: feature checked just above.
        unsafe { add_avx512_impl(a, b) }
    }

    #[target_feature(enable = "avx512f")]
    unsafe fn add_avx512_impl(a: &mut [f32], b: &[f32]) {
        super::add_portable(a, b);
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
            super::affine_row_portable(e, offsets, scale, bias, residual, out);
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

    pub fn avx2(src: &[u64], f: Fields, weights: &[u64], cout_pad: usize, pops: &mut [u32]) {
        assert!(has_avx2(), "AVX2 not available");
        // SAFETY: feature checked just above; bounds asserted by the caller.
        unsafe { avx2_impl(src, f, weights, cout_pad, pops) }
    }

    #[target_feature(enable = "avx512f,avx512vpopcntdq")]
    unsafe fn avx512_impl(
        src: &[u64],
        f: Fields,
        weights: &[u64],
        cout_pad: usize,
        pops: &mut [u32],
    ) {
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
                            *acc =
                                _mm512_add_epi64(*acc, _mm512_popcnt_epi64(_mm512_xor_si512(a, v)));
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
            match layer.cout {
                16 => fused_threshold_impl::<2>(src, f, layer, limits, flips, out),
                32 => fused_threshold_impl::<4>(src, f, layer, limits, flips, out),
                64 => fused_threshold_impl::<8>(src, f, layer, limits, flips, out),
                128 => fused_threshold_impl::<16>(src, f, layer, limits, flips, out),
                _ => unreachable!("fused kernels take 16, 32, 64 or 128 channels"),
            }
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
            match layer.cout {
                16 => fused_affine_impl::<2>(src, f, layer, affine, residual, out),
                32 => fused_affine_impl::<4>(src, f, layer, affine, residual, out),
                64 => fused_affine_impl::<8>(src, f, layer, affine, residual, out),
                128 => fused_affine_impl::<16>(src, f, layer, affine, residual, out),
                _ => unreachable!("fused kernels take 16, 32, 64 or 128 channels"),
            }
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

    #[target_feature(enable = "avx2")]
    unsafe fn avx2_impl(
        src: &[u64],
        f: Fields,
        weights: &[u64],
        cout_pad: usize,
        pops: &mut [u32],
    ) {
        let lut = _mm256_setr_epi8(
            0, 1, 1, 2, 1, 2, 2, 3, 1, 2, 2, 3, 2, 3, 3, 4, 0, 1, 1, 2, 1, 2, 2, 3, 1, 2, 2, 3, 2,
            3, 3, 4,
        );
        let low = _mm256_set1_epi8(0x0f);
        let zero = _mm256_setzero_si256();
        let w = weights.as_ptr();
        let kw = f.segs * f.seg_len;
        for (i, pop) in pops.chunks_exact_mut(cout_pad).take(f.n).enumerate() {
            let mut co = 0;
            while co + 8 <= cout_pad {
                let mut acc = [zero; 2];
                // Byte counts grow by at most 8 per word: flush to 64-bit sums every 31 words.
                for start in (0..kw).step_by(31) {
                    let mut bytes = [zero; 2];
                    for j in start..(start + 31).min(kw) {
                        let (s, jj) = (j / f.seg_len, j % f.seg_len);
                        let a =
                            _mm256_set1_epi64x(src[i * f.px_stride + s * f.seg_stride + jj] as i64);
                        for (r, b) in bytes.iter_mut().enumerate() {
                            // SAFETY: j * cout_pad + co + 4 r + 4 <= kw * cout_pad <= weights.len().
                            let v = unsafe {
                                _mm256_loadu_si256(w.add(j * cout_pad + co + 4 * r).cast())
                            };
                            let x = _mm256_xor_si256(a, v);
                            let lo = _mm256_shuffle_epi8(lut, _mm256_and_si256(x, low));
                            let hi = _mm256_shuffle_epi8(
                                lut,
                                _mm256_and_si256(_mm256_srli_epi16(x, 4), low),
                            );
                            *b = _mm256_add_epi8(*b, _mm256_add_epi8(lo, hi));
                        }
                    }
                    for (a, b) in acc.iter_mut().zip(bytes) {
                        *a = _mm256_add_epi64(*a, _mm256_sad_epu8(b, zero));
                    }
                }
                for (r, a) in acc.iter().enumerate() {
                    let mut lanes = [0u64; 4];
                    // SAFETY: `lanes` is 32 bytes.
                    unsafe { _mm256_storeu_si256(lanes.as_mut_ptr().cast(), *a) };
                    for (l, p) in lanes.iter().zip(&mut pop[co + 4 * r..co + 4 * r + 4]) {
                        *p = *l as u32;
                    }
                }
                co += 8;
            }
        }
    }
}

#[cfg(not(target_arch = "x86_64"))]
mod x86 {
    pub fn has_avx512f() -> bool {
        false
    }
    pub fn tanh_avx512(v: &mut [f32]) {
        super::super::super::layers::act::tanh_in_place(v)
    }
    pub fn add_avx512(a: &mut [f32], b: &[f32]) {
        super::add_portable(a, b)
    }
    pub fn max_pool_pairs_avx512(top: &[f32], bot: &[f32], out: &mut [f32]) {
        super::max_pool_pairs_portable(top, bot, out)
    }
    pub fn transpose16_avx512(_: &[f32], _: usize, _: &mut [f32]) {
        unreachable!("only offered with AVX-512F")
    }
    pub fn pack_avx512(x: &[f32], c: usize, words: usize, out: &mut [u64]) {
        super::pack_scalar(x, c, words, out)
    }
    pub fn threshold_avx512(pop: &[u32], lim: &[i32], flips: &[u64], out: &mut [u64]) {
        super::threshold_scalar(pop, lim, flips, out)
    }
    pub fn affine_row_avx512(
        e: super::RowEpilogue,
        offsets: &[i32],
        scale: &[f32],
        bias: &[f32],
        residual: Option<&[f32]>,
        out: &mut [f32],
    ) {
        super::affine_row_portable(e, offsets, scale, bias, residual, out)
    }
    pub fn has_avx2() -> bool {
        false
    }
    pub fn has_avx512_popcnt() -> bool {
        false
    }
    pub fn fused_threshold_avx512(
        _: &[u64],
        _: super::Fields,
        _: super::FusedLayer,
        _: &[i32],
        _: &[u64],
        _: &mut [u64],
    ) {
        unreachable!("only offered on the AVX-512 path")
    }
    pub fn fused_affine_avx512(
        _: &[u64],
        _: super::Fields,
        _: super::FusedLayer,
        _: (&[i32], &[f32], &[f32]),
        _: Option<&[f32]>,
        _: &mut [f32],
    ) {
        unreachable!("only offered on the AVX-512 path")
    }
    pub fn avx512(src: &[u64], f: super::Fields, w: &[u64], cout_pad: usize, pops: &mut [u32]) {
        super::scalar_fields(src, f, w, cout_pad, pops)
    }
    pub fn avx2(src: &[u64], f: super::Fields, w: &[u64], cout_pad: usize, pops: &mut [u32]) {
        super::scalar_fields(src, f, w, cout_pad, pops)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn threshold_paths_agree() {
        for cout in [1usize, 8, 17, 64, 100, 128] {
            let pop: Vec<u32> = (0..cout).map(|i| (i * 37 % 23) as u32).collect();
            let lim: Vec<i32> = (0..cout).map(|i| (i * 11 % 25) as i32 - 2).collect();
            let flips: Vec<u64> = (0..cout.div_ceil(64))
                .map(|i| 0x5555_0f0f_u64 << i)
                .collect();
            let (mut a, mut b) = (vec![0; flips.len()], vec![0; flips.len()]);
            threshold_bits(&pop, &lim, &flips, &mut a);
            threshold_scalar(&pop, &lim, &flips, &mut b);
            assert_eq!(a, b, "cout = {cout}");
        }
    }

    #[test]
    fn row_epilogue_paths_agree() {
        for (cout, cout_pad) in [(16usize, 16usize), (32, 32), (12, 16), (70, 72), (128, 128)] {
            let n = 5;
            let pops: Vec<u32> = (0..n * cout_pad).map(|i| (i * 37 % 41) as u32).collect();
            let patterns: Vec<u16> = (0..n).map(|i| (i % 3) as u16).collect();
            let table: Vec<i32> = (0..3 * cout_pad)
                .map(|i| (i * 13 % 50) as i32 - 5)
                .collect();
            let scale: Vec<f32> = (0..cout).map(|i| 0.37 - 0.05 * i as f32).collect();
            let bias: Vec<f32> = (0..cout).map(|i| (i as f32 * 0.7).sin()).collect();
            let residual: Vec<f32> = (0..n * cout).map(|i| (i as f32 * 0.3).cos()).collect();
            let flips: Vec<u64> = (0..cout.div_ceil(64)).map(|i| 0x0ff0_33cc << i).collect();
            let e = RowEpilogue {
                pops: &pops,
                cout_pad,
                cout,
                patterns: &patterns,
            };
            let words = cout.div_ceil(64);
            let mut a = vec![0; n * words];
            threshold_row(e, &table, &flips, &mut a);
            // Pixel by pixel, as before the row version.
            for ox in 0..n {
                let pat = usize::from(patterns[ox]);
                let mut word = vec![0; words];
                threshold_scalar(
                    &pops[ox * cout_pad..][..cout],
                    &table[pat * cout_pad..][..cout],
                    &flips,
                    &mut word,
                );
                assert_eq!(word, a[ox * words..(ox + 1) * words]);
            }
            for r in [None, Some(&residual[..])] {
                let (mut x, mut y) = (vec![0.0; n * cout], vec![0.0; n * cout]);
                affine_row(e, &table, &scale, &bias, r, &mut x);
                affine_row_portable(e, &table, &scale, &bias, r, &mut y);
                let bits = |v: &[f32]| v.iter().map(|f| f.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&x), bits(&y), "affine, cout = {cout}");
                let (ox, i) = (n - 1, cout - 1);
                let pat = usize::from(patterns[ox]);
                let acc = table[pat * cout_pad + i] - 2 * pops[ox * cout_pad + i] as i32;
                let want = scale[i] * acc as f32 + bias[i] + r.map_or(0.0, |r| r[ox * cout + i]);
                assert_eq!(x[ox * cout + i].to_bits(), want.to_bits());
            }
        }
    }

    #[test]
    fn packing_paths_agree() {
        for c in [1usize, 5, 16, 17, 64, 70, 128] {
            let x: Vec<f32> = (0..c * 9)
                .map(|i| match i % 7 {
                    0 => -0.0,
                    1 => f32::NAN,
                    2 => 0.0,
                    k => (k as f32 - 4.5) * (i as f32).sin(),
                })
                .collect();
            let words = c.div_ceil(64);
            let (mut a, mut b) = (vec![0; 9 * words], vec![0; 9 * words]);
            pack_signs_row(&x, c, words, &mut a);
            pack_scalar(&x, c, words, &mut b);
            assert_eq!(a, b, "c = {c}");
        }
    }

    #[test]
    fn every_available_path_matches_scalar() {
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        for (kw, cout_pad) in [(1, 8), (9, 16), (18, 128), (40, 40), (72, 64)] {
            let patch: Vec<u64> = (0..kw).map(|_| next()).collect();
            let weights: Vec<u64> = (0..kw * cout_pad).map(|_| next()).collect();
            let mut want = vec![0; cout_pad];
            xor_popcount(KernelPath::Scalar, &patch, &weights, cout_pad, &mut want);
            for path in KernelPath::ALL.into_iter().filter(|p| p.is_available()) {
                let mut got = vec![0; cout_pad];
                xor_popcount(path, &patch, &weights, cout_pad, &mut got);
                assert_eq!(got, want, "{path:?} kw {kw} cout {cout_pad}");
            }
        }
    }
}
