//! Unit tests of the kernels and helpers: every path this CPU has against the portable one.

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

#[test]
fn every_path_counts_the_largest_sums_exactly() {
    // Every bit differs: 64 per word, the byte counts at their limit of 8 per word, over
    // more words than one flush holds.
    for (kw, cout_pad) in [(31, 8), (32, 8), (63, 16), (100, 24)] {
        let patch = vec![0u64; kw];
        let weights = vec![u64::MAX; kw * cout_pad];
        for path in KernelPath::ALL.into_iter().filter(|p| p.is_available()) {
            let mut got = vec![0; cout_pad];
            xor_popcount(path, &patch, &weights, cout_pad, &mut got);
            assert!(got.iter().all(|&p| p == 64 * kw as u32), "{path:?} kw {kw}");
        }
    }
}
