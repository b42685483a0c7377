//! Sensor effects do what their parameters say, on synthetic frames (no GPU needed): noise of
//! standard deviation s measures s, blur removes high-frequency energy, exposure scales and
//! brightness offsets, labels and depth stay untouched, and the same seed gives the same
//! bytes while a different seed does not.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use roboloop_render::{Frame, SensorEffects, apply_sensor_effects};

fn flat_frame(w: u32, h: u32, value: u8) -> Frame {
    let mut f = Frame::new();
    f.resize(w, h);
    for px in f.color_rgba.chunks_exact_mut(4) {
        px.copy_from_slice(&[value, value, value, 255]);
    }
    f
}

fn checker_frame(w: u32, h: u32) -> Frame {
    let mut f = flat_frame(w, h, 0);
    for y in 0..h {
        for x in 0..w {
            let v = if (x + y) % 2 == 0 { 230 } else { 25 };
            let i = 4 * f.index(x, y);
            f.color_rgba[i..i + 3].copy_from_slice(&[v, v, v]);
        }
    }
    f
}

fn channel_values(f: &Frame) -> Vec<f64> {
    f.color_rgba
        .chunks_exact(4)
        .flat_map(|px| px[..3].iter().map(|&c| f64::from(c) / 255.0))
        .collect()
}

/// Sum of squared differences between horizontal and vertical neighbours.
fn high_frequency_energy(f: &Frame) -> f64 {
    let v = |x: u32, y: u32| f64::from(f.color_rgba[4 * f.index(x, y)]);
    let mut e = 0.0;
    for y in 0..f.height - 1 {
        for x in 0..f.width - 1 {
            e += (v(x + 1, y) - v(x, y)).powi(2) + (v(x, y + 1) - v(x, y)).powi(2);
        }
    }
    e
}

#[test]
fn noise_std_is_what_was_asked() {
    for s in [0.01f32, 0.05] {
        let mut f = flat_frame(160, 120, 128);
        let effects = SensorEffects {
            noise_std: s,
            ..Default::default()
        };
        apply_sensor_effects(
            &mut f,
            &effects,
            &mut ChaCha8Rng::seed_from_u64(1),
            &mut Vec::new(),
        );
        let v = channel_values(&f);
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        let std = (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / v.len() as f64).sqrt();
        // 8-bit rounding adds 1/255/sqrt(12) = 0.0011 in quadrature.
        let want = (f64::from(s).powi(2) + (1.0f64 / 255.0).powi(2) / 12.0).sqrt();
        assert!(
            (std - want).abs() < 0.05 * want,
            "asked {s}, measured {std:.5}"
        );
        assert!((mean - 128.0 / 255.0).abs() < 0.002, "mean moved to {mean}");
        assert!(f.color_rgba.chunks_exact(4).all(|px| px[3] == 255));
    }
}

#[test]
fn blur_removes_high_frequencies() {
    let original = checker_frame(64, 48);
    let before = high_frequency_energy(&original);
    let mut last = before;
    let mut scratch = Vec::new();
    for sigma in [0.5f32, 1.0, 2.0] {
        let mut f = original.clone();
        let effects = SensorEffects {
            blur_sigma_px: sigma,
            ..Default::default()
        };
        apply_sensor_effects(
            &mut f,
            &effects,
            &mut ChaCha8Rng::seed_from_u64(1),
            &mut scratch,
        );
        let after = high_frequency_energy(&f);
        assert!(
            after < 0.2 * before,
            "sigma {sigma}: energy {after} vs {before} unblurred"
        );
        assert!(
            after <= last,
            "sigma {sigma}: energy {after} above {last} at a smaller sigma"
        );
        last = after;
        // The mean brightness is preserved (normalised kernel).
        let mean = |f: &Frame| channel_values(f).iter().sum::<f64>() / (3 * 64 * 48) as f64;
        assert!((mean(&f) - mean(&original)).abs() < 0.01);
    }
    assert!(last < 0.01 * before);
}

#[test]
fn exposure_scales_and_brightness_offsets() {
    let mut f = flat_frame(8, 8, 100);
    let effects = SensorEffects {
        exposure: 1.5,
        brightness: 0.05,
        ..Default::default()
    };
    apply_sensor_effects(
        &mut f,
        &effects,
        &mut ChaCha8Rng::seed_from_u64(1),
        &mut Vec::new(),
    );
    let want = ((100.0 / 255.0 * 1.5 + 0.05) * 255.0f32).round() as u8;
    assert!(
        f.color_rgba.chunks_exact(4).all(|px| px[..3] == [want; 3]),
        "expected {want}"
    );
    let mut dark = flat_frame(8, 8, 200);
    let half = SensorEffects {
        exposure: 0.5,
        ..Default::default()
    };
    apply_sensor_effects(
        &mut dark,
        &half,
        &mut ChaCha8Rng::seed_from_u64(1),
        &mut Vec::new(),
    );
    assert_eq!(dark.color_rgba[0], 100);
    // Saturation clips instead of wrapping.
    let mut bright = flat_frame(8, 8, 200);
    let over = SensorEffects {
        exposure: 4.0,
        ..Default::default()
    };
    apply_sensor_effects(
        &mut bright,
        &over,
        &mut ChaCha8Rng::seed_from_u64(1),
        &mut Vec::new(),
    );
    assert_eq!(bright.color_rgba[0], 255);
}

#[test]
fn same_seed_same_bytes_and_labels_untouched() {
    let effects = SensorEffects {
        noise_std: 0.02,
        blur_sigma_px: 0.8,
        exposure: 1.2,
        brightness: -0.05,
    };
    let run = |seed: u64| {
        let mut f = checker_frame(40, 30);
        f.class_id
            .iter_mut()
            .enumerate()
            .for_each(|(i, c)| *c = (i % 7) as u8);
        f.depth_m
            .iter_mut()
            .enumerate()
            .for_each(|(i, d)| *d = i as f32 * 0.01);
        let labels = (f.class_id.clone(), f.instance_id.clone(), f.depth_m.clone());
        apply_sensor_effects(
            &mut f,
            &effects,
            &mut ChaCha8Rng::seed_from_u64(seed),
            &mut Vec::new(),
        );
        assert_eq!(
            labels,
            (f.class_id.clone(), f.instance_id.clone(), f.depth_m.clone())
        );
        f.color_rgba
    };
    assert_eq!(run(7), run(7));
    assert_ne!(run(7), run(8));
    // Bad numbers mean "no effect" rather than a crash or NaN bytes.
    let mut f = checker_frame(8, 8);
    let before = f.color_rgba.clone();
    let bad = SensorEffects {
        noise_std: f32::NAN,
        blur_sigma_px: f32::INFINITY,
        exposure: f32::NAN,
        brightness: f32::NEG_INFINITY,
    };
    apply_sensor_effects(
        &mut f,
        &bad,
        &mut ChaCha8Rng::seed_from_u64(1),
        &mut Vec::new(),
    );
    assert_eq!(f.color_rgba, before);
}
