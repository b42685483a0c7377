//! The x86 kernels' names on other architectures: no AVX path is available, and each
//! helper runs its portable version.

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
pub fn tanh_avx2(v: &mut [f32]) {
    super::super::super::layers::act::tanh_in_place(v)
}
pub fn add_avx2(a: &mut [f32], b: &[f32]) {
    super::add_portable(a, b)
}
pub fn max_pool_pairs_avx2(top: &[f32], bot: &[f32], out: &mut [f32]) {
    super::max_pool_pairs_portable(top, bot, out)
}
pub fn pack_avx2(x: &[f32], c: usize, words: usize, out: &mut [u64]) {
    super::pack_scalar(x, c, words, out)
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
    unreachable!("only offered on the x86-64 AVX paths")
}
pub fn fused_affine_avx512(
    _: &[u64],
    _: super::Fields,
    _: super::FusedLayer,
    _: (&[i32], &[f32], &[f32]),
    _: Option<&[f32]>,
    _: &mut [f32],
) {
    unreachable!("only offered on the x86-64 AVX paths")
}
// The AVX2 fused kernels take the same arguments and are as unreachable here.
pub use self::{
    fused_affine_avx512 as fused_affine_avx2, fused_threshold_avx512 as fused_threshold_avx2,
};
pub fn avx512(src: &[u64], f: super::Fields, w: &[u64], cout_pad: usize, pops: &mut [u32]) {
    super::scalar_fields(src, f, w, cout_pad, pops)
}
pub fn avx2(src: &[u64], f: super::Fields, w: &[u64], cout_pad: usize, pops: &mut [u32]) {
    super::scalar_fields(src, f, w, cout_pad, pops)
}
