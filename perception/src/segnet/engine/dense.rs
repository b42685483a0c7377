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
