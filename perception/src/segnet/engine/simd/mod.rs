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
//! - [`KernelPath::Neon`] (aarch64): `veor` + `vcnt` byte popcounts, widened every 31
//!   words (`neon.rs`).
//! - [`KernelPath::Scalar`]: `u64::count_ones`, portable.
//!
//! All three compute the same integers; `tests/segnet_engine.rs` checks each path that
//! the CPU has against the plain reference. Two helpers around the kernel, packing signs
//! ([`pack_signs_row`]) and turning popcounts into output bits ([`threshold_bits`]), use
//! AVX-512F whenever the CPU has it, whatever the path; their versions give identical bits
//! (unit tests below), so the path choice changes speed only.
// Unsafe code is confined to this module (`x86.rs`, `neon.rs`). Invariants: (1) a `#[target_feature]` function is
// only called after `KernelPath::is_available` saw the feature at run time
// (`is_x86_feature_detected!`), which `Engine::new` enforces and `xor_popcount` re-checks
// with a debug assertion; (2) every unaligned load/store stays inside slices whose lengths
// are asserted at the top of `xor_popcount` (`weights.len() >= kw * cout_pad`,
// `pop.len() >= cout_pad`, `cout_pad % 8 == 0`).
#![allow(unsafe_code)]

/// `scale * acc + bias` (the epilogue both the engine and the reference use).
#[inline]
pub fn affine(acc: i32, scale: f32, bias: f32) -> f32 {
    scale * acc as f32 + bias
}

/// Whether `affine(acc, scale, bias) >= 0`: the output bit (sign(0) = +1).
pub fn sign_bit(acc: i32, scale: f32, bias: f32) -> bool {
    affine(acc, scale, bias) >= 0.0
}

/// Which popcount implementation runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum KernelPath {
    /// Portable `count_ones`.
    Scalar,
    /// AVX2 nibble-lookup popcount.
    Avx2,
    /// AVX-512 VPOPCNTDQ.
    Avx512,
    /// aarch64 NEON byte popcounts.
    Neon,
}

impl KernelPath {
    /// All paths, fastest first.
    pub const ALL: [KernelPath; 4] = [
        KernelPath::Avx512,
        KernelPath::Avx2,
        KernelPath::Neon,
        KernelPath::Scalar,
    ];

    /// Whether this CPU can run the path (detected at run time).
    pub fn is_available(self) -> bool {
        match self {
            KernelPath::Scalar => true,
            KernelPath::Avx2 => x86::has_avx2(),
            KernelPath::Avx512 => x86::has_avx512_popcnt(),
            KernelPath::Neon => neon::has_neon(),
        }
    }

    /// The fastest available path.
    pub fn detect() -> Self {
        Self::ALL
            .into_iter()
            .find(|p| p.is_available())
            .unwrap_or(KernelPath::Scalar)
    }

    /// A short name (`avx512`, `avx2`, `neon`, `scalar`).
    pub fn name(self) -> &'static str {
        match self {
            KernelPath::Scalar => "scalar",
            KernelPath::Avx2 => "avx2",
            KernelPath::Avx512 => "avx512",
            KernelPath::Neon => "neon",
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
        KernelPath::Neon => neon::neon(src, f, weights, cout_pad, pops),
    }
}

/// Packs one image row of pixel-major floats (`x`: `n` pixels of `c` values) into sign bits,
/// `words` per pixel (`out`: `n * words`), bit 1 where the value is `>= 0` (NaN gives 0).
/// AVX-512F (one compare per 16 channels) or AVX2 (per 8) when available, portable
/// otherwise; the bits are the same either way.
pub fn pack_signs_row(x: &[f32], c: usize, words: usize, out: &mut [u64]) {
    assert!(c > 0 && words == c.div_ceil(64), "pack: words per pixel");
    assert!(x.len().is_multiple_of(c), "pack: whole pixels");
    let n = x.len() / c;
    assert!(out.len() >= n * words, "pack: output row");
    if x86::has_avx512f() {
        x86::pack_avx512(x, c, words, out);
    } else if x86::has_avx2() {
        x86::pack_avx2(x, c, words, out);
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
/// bits of [`affine`] followed by a separate residual addition).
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
    check_affine(e.patterns.len(), e.cout, scale, bias, residual, out);
    if x86::has_avx512f() {
        x86::affine_row_avx512(e, offsets, scale, bias, residual, out);
    } else {
        affine_row_portable(e, offsets, scale, bias, residual, out);
    }
}

/// The sizes an f32 epilogue of `pixels x cout` values needs.
fn check_affine(
    pixels: usize,
    cout: usize,
    scale: &[f32],
    bias: &[f32],
    residual: Option<&[f32]>,
    out: &[f32],
) {
    let n = pixels * cout;
    assert!(
        scale.len() >= cout && bias.len() >= cout,
        "affine: constants"
    );
    assert!(out.len() >= n, "affine: output row");
    assert!(
        residual.is_none_or(|r| r.len() >= n),
        "affine: residual row"
    );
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
            dst[i] = affine(off[i] - 2 * pop[i] as i32, scale[i], bias[i]);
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
/// `cout_pad` on `path`: AVX-512 or AVX2 with 16, 32, 64 or 128 channels, no padding.
fn fused_fits(path: KernelPath, cout: usize, cout_pad: usize) -> bool {
    matches!(path, KernelPath::Avx512 | KernelPath::Avx2)
        && cout == cout_pad
        && matches!(cout, 16 | 32 | 64 | 128)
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
    if path == KernelPath::Avx512 {
        x86::fused_threshold_avx512(src, f, layer, limits, &flips[..words], out);
    } else {
        x86::fused_threshold_avx2(src, f, layer, limits, &flips[..words], out);
    }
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
    check_affine(f.n, layer.cout, scale, bias, residual, out);
    if path == KernelPath::Avx512 {
        x86::fused_affine_avx512(src, f, layer, (offsets, scale, bias), residual, out);
    } else {
        x86::fused_affine_avx2(src, f, layer, (offsets, scale, bias), residual, out);
    }
    true
}

/// [`tanh_fast`] of every element in place, compiled for AVX-512F or AVX2 where the CPU
/// has it (16 or 8 lanes instead of the baseline's 4). Each lane evaluates the same expression as
/// [`layers::act::tanh_in_place`](super::super::layers::act::tanh_in_place) (no FMA
/// contraction), so the bits are the same.
pub fn tanh_in_place(v: &mut [f32]) {
    if x86::has_avx512f() {
        x86::tanh_avx512(v);
    } else if x86::has_avx2() {
        x86::tanh_avx2(v);
    } else {
        super::super::layers::act::tanh_in_place(v);
    }
}

/// `a[i] += b[i]`, compiled for AVX-512F or AVX2 where the CPU has it (same bits either
/// way).
pub fn add_in_place(a: &mut [f32], b: &[f32]) {
    if x86::has_avx512f() {
        x86::add_avx512(a, b);
    } else if x86::has_avx2() {
        x86::add_avx2(a, b);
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
/// AVX-512F or AVX2 where the CPU has it.
pub fn max_pool_pairs(top: &[f32], bot: &[f32], out: &mut [f32]) {
    if x86::has_avx512f() {
        x86::max_pool_pairs_avx512(top, bot, out);
    } else if x86::has_avx2() {
        x86::max_pool_pairs_avx2(top, bot, out);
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
mod x86;

// The same names off x86-64 (no AVX path available; portable helpers).
#[cfg(not(target_arch = "x86_64"))]
#[path = "fallback.rs"]
mod x86;

#[cfg(target_arch = "aarch64")]
mod neon;

// The NEON path's names elsewhere: never available.
#[cfg(not(target_arch = "aarch64"))]
mod neon {
    pub fn has_neon() -> bool {
        false
    }
    pub fn neon(src: &[u64], f: super::Fields, w: &[u64], cout_pad: usize, pops: &mut [u32]) {
        super::scalar_fields(src, f, w, cout_pad, pops)
    }
}

#[cfg(test)]
mod tests;
