//! Morphology against the textbook definition, and the bit-packed path against the byte
//! paths.

use super::bits::pack8;
use super::*;

/// splitmix64: a deterministic test stream without a dependency.
fn rng(seed: &mut u64) -> u64 {
    *seed = seed.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *seed;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

fn random_mask(w: u32, h: u32, percent: u64, seed: &mut u64) -> Mask {
    Mask::from_fn(w, h, |_, _| rng(seed) % 100 < percent)
}

fn offsets(element: StructuringElement) -> Vec<(i64, i64)> {
    let (r, disc) = match element {
        StructuringElement::Square { radius } => (i64::from(radius), false),
        StructuringElement::Disc { radius } => (i64::from(radius), true),
    };
    let mut out = Vec::new();
    for dy in -r..=r {
        for dx in -r..=r {
            if !disc || dx * dx + dy * dy <= r * r {
                out.push((dx, dy));
            }
        }
    }
    out
}

/// The textbook definition, O(pixels * element size), with the documented borders.
fn brute(src: &Mask, element: StructuringElement, dilate: bool) -> Mask {
    let offs = offsets(element);
    Mask::from_fn(src.width, src.height, |x, y| {
        let inside = offs.iter().filter_map(|&(dx, dy)| {
            let (nx, ny) = (i64::from(x) + dx, i64::from(y) + dy);
            let ok = nx >= 0 && ny >= 0 && nx < src.width.into() && ny < src.height.into();
            ok.then(|| src.get(nx as u32, ny as u32))
        });
        let mut inside = inside;
        if dilate {
            inside.any(|b| b)
        } else {
            inside.all(|b| b)
        }
    })
}

#[test]
fn dilate_and_erode_match_brute_force_on_random_masks() {
    let mut seed = 7;
    let mut morph = Morphology::new();
    let mut out = Mask::default();
    for trial in 0..60u32 {
        let (w, h) = (1 + trial % 23, 1 + (trial * 7) % 19);
        let density = [5, 30, 50, 70, 95][trial as usize % 5];
        let src = random_mask(w, h, density, &mut seed);
        // Radii from 8 take the envelope row pass; 13 exceeds the largest mask side.
        for radius in [0, 1, 2, 3, 4, 7, 8, 9, 13] {
            for element in [
                StructuringElement::Square { radius },
                StructuringElement::Disc { radius },
            ] {
                morph.dilate(&src, element, &mut out).expect("sized");
                assert_eq!(
                    out,
                    brute(&src, element, true),
                    "dilate {element:?} {w}x{h}"
                );
                morph.erode(&src, element, &mut out).expect("sized");
                assert_eq!(
                    out,
                    brute(&src, element, false),
                    "erode {element:?} {w}x{h}"
                );
            }
        }
    }
}

#[test]
fn pack8_gathers_the_nonzero_bytes() {
    let mut seed = 3;
    for _ in 0..1000 {
        let bytes = rng(&mut seed)
            .to_le_bytes()
            .map(|b| if b % 3 == 0 { 0 } else { b });
        let want = bytes
            .iter()
            .enumerate()
            .fold(0u64, |acc, (i, &b)| acc | (u64::from(b != 0) << i));
        assert_eq!(pack8(u64::from_le_bytes(bytes)), want, "{bytes:?}");
    }
}

/// The bit-packed path on rows of one to four words, against the textbook definition
/// and against the byte paths it replaces.
#[test]
fn bit_path_matches_brute_force_and_the_byte_paths_on_wide_masks() {
    let mut seed = 5;
    let mut morph = Morphology::new();
    let (mut out, mut bytes) = (Mask::default(), Mask::default());
    for trial in 0..24u32 {
        let (w, h) = (
            [63, 64, 65, 127, 160, 200][trial as usize % 6],
            3 + trial % 11,
        );
        let src = random_mask(w, h, [10, 50, 90][trial as usize % 3], &mut seed);
        for radius in [0, 1, 2, 3, 5, 9, 40] {
            for element in [
                StructuringElement::Square { radius },
                StructuringElement::Disc { radius },
            ] {
                for target in [0u8, 1] {
                    morph
                        .spread(&src, element, target, &mut out)
                        .expect("sized");
                    if radius <= 5 {
                        let want = brute(&src, element, target == 1);
                        assert_eq!(out, want, "{element:?} {target} {w}x{h}");
                    }
                    bytes.resize(w, h);
                    match element {
                        StructuringElement::Square { radius } => {
                            morph.spread_square(&src, radius, target, &mut bytes)
                        }
                        StructuringElement::Disc { radius } => {
                            morph.spread_disc(&src, radius, target, &mut bytes)
                        }
                    }
                    assert_eq!(out, bytes, "bytes {element:?} {target} {w}x{h}");
                }
            }
        }
    }
    let empty = Mask::new(0, 5);
    morph
        .close(&empty, StructuringElement::Disc { radius: 2 }, &mut out)
        .expect("sized");
    assert_eq!((out.width, out.height, out.data.len()), (0, 5, 0));
}

#[test]
fn close_and_open_compose_the_references() {
    let mut seed = 11;
    let mut morph = Morphology::new();
    let (mut out, mut in_place) = (Mask::default(), Mask::default());
    for _ in 0..20 {
        let src = random_mask(131, 17, 60, &mut seed);
        let element = StructuringElement::Disc { radius: 2 };
        morph.close(&src, element, &mut out).expect("sized");
        let want = brute(&brute(&src, element, true), element, false);
        assert_eq!(out, want);
        in_place.clone_from(&src);
        morph.close_in_place(&mut in_place, element).expect("sized");
        assert_eq!(in_place, want);
        // Closing is extensive: it never removes a positive pixel.
        assert!(src.data.iter().zip(&out.data).all(|(&s, &o)| o >= s));
        morph.open(&src, element, &mut out).expect("sized");
        assert_eq!(out, brute(&brute(&src, element, false), element, true));
        in_place.clone_from(&src);
        morph.open_in_place(&mut in_place, element).expect("sized");
        assert_eq!(in_place, out);
    }
}

#[test]
fn closing_fills_small_holes_but_keeps_the_outline() {
    // A 40x30 floor patch on a 60x50 background, with 1-2 px holes punched into it.
    let floor = |x: u32, y: u32| (10..50).contains(&x) && (10..40).contains(&y);
    let holes = [(15, 15), (30, 20), (31, 20), (30, 21), (44, 33), (20, 35)];
    let src = Mask::from_fn(60, 50, |x, y| floor(x, y) && !holes.contains(&(x, y)));
    let mut closed = Mask::default();
    Morphology::new()
        .close(&src, StructuringElement::Disc { radius: 2 }, &mut closed)
        .expect("sized");
    assert_eq!(closed, Mask::from_fn(60, 50, floor));
    let broken = Mask {
        width: 4,
        height: 4,
        data: vec![0; 3],
    };
    let element = StructuringElement::Square { radius: 1 };
    assert!(
        Morphology::new()
            .close(&broken, element, &mut closed)
            .is_err()
    );
}
