//! The aarch64 XNOR-popcount kernel: `veor` + `vcnt` (byte popcounts), NEON being part of
//! every aarch64 CPU (the `aarch64-unknown-linux-gnu` baseline), so the path needs no
//! run-time detection.
//!
//! One pass covers 8 output channels in 4 registers of two 64-bit words. The byte counts
//! of each register grow by at most 8 per input word, so they are summed in bytes for 31
//! words at a time (31 x 8 = 248 < 256) and then widened once into 64-bit lanes
//! (`vpaddl` u8 -> u16 -> u32, `vpadal` into u64): three widening instructions per 31
//! words, where the portable `count_ones` reduces every word to a scalar.

use core::arch::aarch64::{
    uint64x2_t, vaddq_u8, vcntq_u8, vdupq_n_u8, vdupq_n_u64, veorq_u64, vgetq_lane_u64, vld1q_u64,
    vpadalq_u32, vpaddlq_u8, vpaddlq_u16, vreinterpretq_u8_u64,
};

use super::Fields;

/// Always true: NEON is part of the aarch64 baseline.
pub fn has_neon() -> bool {
    true
}

pub fn neon(src: &[u64], f: Fields, weights: &[u64], cout_pad: usize, pops: &mut [u32]) {
    let kw = f.segs * f.seg_len;
    let w = weights.as_ptr();
    for (i, pop) in pops.chunks_exact_mut(cout_pad).take(f.n).enumerate() {
        let mut co = 0;
        while co + 8 <= cout_pad {
            // SAFETY (every intrinsic below): NEON is always present on aarch64; the only
            // memory access is `vld1q_u64`, bounded as stated there.
            let mut acc: [uint64x2_t; 4] = unsafe { [vdupq_n_u64(0); 4] };
            for start in (0..kw).step_by(31) {
                let mut bytes = unsafe { [vdupq_n_u8(0); 4] };
                for j in start..(start + 31).min(kw) {
                    let (s, jj) = (j / f.seg_len, j % f.seg_len);
                    let a = unsafe { vdupq_n_u64(src[i * f.px_stride + s * f.seg_stride + jj]) };
                    for (r, b) in bytes.iter_mut().enumerate() {
                        // SAFETY: j * cout_pad + co + 2 r + 2 <= kw * cout_pad <= weights.len()
                        // (asserted by `xor_popcount_fields`).
                        unsafe {
                            let v = vld1q_u64(w.add(j * cout_pad + co + 2 * r));
                            *b = vaddq_u8(*b, vcntq_u8(vreinterpretq_u8_u64(veorq_u64(a, v))));
                        }
                    }
                }
                for (a, b) in acc.iter_mut().zip(bytes) {
                    *a = unsafe { vpadalq_u32(*a, vpaddlq_u16(vpaddlq_u8(b))) };
                }
            }
            for (r, a) in acc.iter().enumerate() {
                let (lo, hi) = unsafe { (vgetq_lane_u64::<0>(*a), vgetq_lane_u64::<1>(*a)) };
                pop[co + 2 * r] = lo as u32;
                pop[co + 2 * r + 1] = hi as u32;
            }
            co += 8;
        }
    }
}
