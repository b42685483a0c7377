//! The x86-64 kernels: AVX-512 and AVX2 `#[target_feature]` functions behind safe wrappers
//! that check the feature first (see the invariants in the module above).

mod avx2;
mod avx512;

pub use avx2::*;
pub use avx512::*;

use crate::segnet::layers::act::tanh_fast;

pub fn has_avx2() -> bool {
    is_x86_feature_detected!("avx2")
}

pub fn has_avx512_popcnt() -> bool {
    is_x86_feature_detected!("avx512f") && is_x86_feature_detected!("avx512vpopcntdq")
}

pub fn has_avx512f() -> bool {
    is_x86_feature_detected!("avx512f")
}

/// `pub fn $name(args) { $body }` with `$body` compiled for `$feature` (wider registers
/// for the same scalar expression: the same bits), after checking that the CPU has it.
macro_rules! compiled_for {
    ($feature:literal, $has:ident, $name:ident($($arg:ident: $ty:ty),*) $body:block) => {
        pub fn $name($($arg: $ty),*) {
            #[target_feature(enable = $feature)]
            unsafe fn inner($($arg: $ty),*) $body
            assert!($has(), concat!($feature, " not available"));
            // SAFETY: the feature is checked just above.
            unsafe { inner($($arg),*) }
        }
    };
}

compiled_for!("avx512f", has_avx512f, tanh_avx512(v: &mut [f32]) {
    for x in v {
        *x = tanh_fast(*x);
    }
});
compiled_for!("avx2", has_avx2, tanh_avx2(v: &mut [f32]) {
    for x in v {
        *x = tanh_fast(*x);
    }
});
compiled_for!("avx512f", has_avx512f, max_pool_pairs_avx512(
    top: &[f32], bot: &[f32], out: &mut [f32]
) {
    super::max_pool_pairs_portable(top, bot, out);
});
compiled_for!("avx2", has_avx2, max_pool_pairs_avx2(
    top: &[f32], bot: &[f32], out: &mut [f32]
) {
    super::max_pool_pairs_portable(top, bot, out);
});
compiled_for!("avx512f", has_avx512f, add_avx512(a: &mut [f32], b: &[f32]) {
    super::add_portable(a, b);
});
compiled_for!("avx2", has_avx2, add_avx2(a: &mut [f32], b: &[f32]) {
    super::add_portable(a, b);
});
