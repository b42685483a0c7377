//! The XNOR-popcount engine computes exactly what the plain reference computes, on every
//! kernel path this CPU has (paths it lacks are reported and skipped), for binary and
//! real encoders, channel counts above 64 (several words per pixel) and odd frame sizes
//! (borders, odd pooling); and its masks agree with the trained model's own eval-mode
//! forward pass (the folding of batch norm and the XNOR scale is right).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use roboloop_perception::Mask;
use roboloop_perception::segnet::{
    Augment, Control, Dataset, Engine, FoldedNet, KernelPath, Model, ModelConfig, TrainConfig,
    reference_logit_diff, synthetic_floor_scene, train,
};

/// Random batch-norm statistics and affines, so thresholds fall everywhere (negative
/// gammas included, which flip the threshold's direction).
fn randomize_norms(model: &mut Model, seed: u64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    for p in &mut model.params.params {
        let range = if p.name.ends_with(".gamma") {
            -1.5..1.5
        } else if p.name.ends_with(".beta") {
            -0.5..0.5
        } else if p.name.ends_with(".running_mean") {
            -4.0..4.0
        } else if p.name.ends_with(".running_var") {
            0.3..6.0
        } else {
            continue;
        };
        p.data
            .iter_mut()
            .for_each(|v| *v = rng.random_range(range.clone()));
    }
}

fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

#[test]
fn engine_matches_the_reference_bit_for_bit_on_every_path() {
    let cases = [
        (ModelConfig::binary_segnet(8), 48, 36),
        (ModelConfig::binary_segnet(16), 67, 51),
        // 12, 24 and 48 channels: 24 spill a kernel row's third pixel across two words.
        (ModelConfig::binary_segnet(12), 45, 35),
        (
            ModelConfig {
                binary_encoder: false,
                ..ModelConfig::binary_segnet(8)
            },
            41,
            33,
        ),
        (ModelConfig::real_segnet(4), 38, 30),
        // A stem of 6 channels (4 + 2 per pass) over 101 output columns (80 + 21 per row)
        // of an odd-width frame.
        (ModelConfig::binary_segnet(6), 203, 30),
    ];
    let mut ran = Vec::new();
    for (i, (config, w, h)) in cases.into_iter().enumerate() {
        let mut model = Model::new(config, i as u64).expect("valid");
        randomize_norms(&mut model, 100 + i as u64);
        let net = FoldedNet::from_model(&model).expect("segnet");
        let mut rng = ChaCha8Rng::seed_from_u64(7 + i as u64);
        let scene = synthetic_floor_scene(w, h, &mut rng);
        let want = reference_logit_diff(&net, &scene.rgb, w, h).expect("frame size");
        let mut distinct = bits(&want);
        distinct.sort_unstable();
        distinct.dedup();
        assert!(distinct.len() > want.len() / 4, "degenerate test output");
        for path in KernelPath::ALL {
            if !path.is_available() {
                eprintln!("skipping kernel path {} (not on this CPU)", path.name());
                continue;
            }
            let mut engine = Engine::new(&net, w, h, path).expect("engine");
            let mut mask = Mask::default();
            for _ in 0..2 {
                engine
                    .segment(&scene.rgb, w, h, &mut mask)
                    .expect("segments");
                assert_eq!(
                    bits(engine.logit_diff()),
                    bits(&want),
                    "{config:?} on {}",
                    path.name()
                );
            }
            let want_mask: Vec<u8> = want.iter().map(|&d| u8::from(d > 0.0)).collect();
            assert_eq!(mask.data, want_mask);
            // The renderer's RGBA readback, alpha set to noise: the same logits.
            let rgba: Vec<u8> = scene
                .rgb
                .chunks_exact(3)
                .enumerate()
                .flat_map(|(i, px)| [px[0], px[1], px[2], (i * 37 % 251) as u8])
                .collect();
            engine
                .segment_rgba(&rgba, w, h, &mut mask)
                .expect("segments");
            assert_eq!(
                bits(engine.logit_diff()),
                bits(&want),
                "rgba on {}",
                path.name()
            );
            ran.push(path);
        }
    }
    assert!(ran.contains(&KernelPath::Scalar));
    // NEON is part of the aarch64 baseline: its path must have run there.
    #[cfg(target_arch = "aarch64")]
    assert!(ran.contains(&KernelPath::Neon));
}

#[test]
fn unavailable_paths_and_wrong_frame_sizes_are_errors() {
    let model = Model::new(ModelConfig::binary_segnet(4), 1).expect("valid");
    let net = FoldedNet::from_model(&model).expect("segnet");
    for path in KernelPath::ALL {
        assert_eq!(Engine::new(&net, 32, 24, path).is_ok(), path.is_available());
    }
    let mut engine = Engine::new(&net, 32, 24, KernelPath::Scalar).expect("scalar");
    let mut mask = Mask::default();
    assert!(
        engine
            .segment(&[0; 32 * 24 * 3], 24, 32, &mut mask)
            .is_err()
    );
    assert!(engine.segment(&[0; 10], 32, 24, &mut mask).is_err());
    // An RGB-sized buffer is not an RGBA frame.
    assert!(
        engine
            .segment_rgba(&[0; 32 * 24 * 3], 32, 24, &mut mask)
            .is_err()
    );
    let irdc = Model::new(ModelConfig::irdc(4), 1).expect("valid");
    assert!(FoldedNet::from_model(&irdc).is_err());
}

#[test]
fn engine_masks_agree_with_the_trained_models_forward_pass() {
    let (w, h) = (48, 32);
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let samples = (0..24)
        .map(|_| synthetic_floor_scene(w, h, &mut rng))
        .collect();
    let data = Dataset::new(w, h, samples).expect("sizes");
    let mut config = TrainConfig::new(ModelConfig::binary_segnet(8), 6, 4);
    config.batch_size = 4;
    config.augment = Augment::none();
    let mut model = train(&config, &data, |_| Control::Continue)
        .expect("trains")
        .model;
    let mut engine = Engine::from_model(&model, w, h).expect("engine");
    let (mut a, mut b) = (Mask::default(), Mask::default());
    let (mut same, mut total) = (0, 0);
    for s in &data.samples[..6] {
        model.predict(&s.rgb, w, h, &mut a).expect("predicts");
        engine.segment(&s.rgb, w, h, &mut b).expect("segments");
        same += a.data.iter().zip(&b.data).filter(|(x, y)| x == y).count();
        total += a.data.len();
    }
    let agreement = same as f64 / total as f64;
    assert!(agreement > 0.97, "engine vs model agreement {agreement}");
}

#[test]
fn the_folded_file_loads_to_the_same_network_and_bit_identical_logits() {
    let (w, h) = (48u32, 36u32);
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let rgb: Vec<u8> = (0..w * h * 3).map(|_| rng.random()).collect();
    for (config, seed) in [
        (ModelConfig::binary_segnet(16), 5),
        (ModelConfig::binary_segnet(12), 6),
        (ModelConfig::real_segnet(4), 7),
    ] {
        let mut model = Model::new(config, seed).expect("valid");
        randomize_norms(&mut model, seed);
        let folded = FoldedNet::from_model(&model).expect("folds");
        let bytes = folded
            .to_safetensors(model.parameter_count())
            .expect("serialises");
        let (back, parameters) = FoldedNet::from_safetensors(&bytes).expect("loads");
        assert_eq!(parameters, model.parameter_count());
        assert!(
            back == folded,
            "{}: the folded network changed",
            config.arch.name()
        );
        let mut logits = Vec::new();
        for net in [&folded, &back] {
            let mut engine = Engine::new(net, w, h, KernelPath::Scalar).expect("engine");
            let mut mask = Mask::new(w, h);
            engine.segment(&rgb, w, h, &mut mask).expect("segments");
            logits.push(bits(engine.logit_diff()));
        }
        assert_eq!(logits[0], logits[1]);
        if config == ModelConfig::binary_segnet(16) {
            // 1 bit a binary weight: the file is a small fraction of the f32 model's.
            let f32_file = model.to_safetensors().expect("model file").len();
            assert!(
                bytes.len() * 20 < f32_file,
                "{} against {f32_file} bytes",
                bytes.len()
            );
        }
        // A file with a tensor missing or of the wrong shape names it.
        let st = safetensors::SafeTensors::deserialize(&bytes).expect("parses");
        let (_, meta) = safetensors::SafeTensors::read_metadata(&bytes).expect("header");
        let mut views: Vec<(String, safetensors::tensor::TensorView<'_>)> = st
            .tensors()
            .into_iter()
            .filter(|(n, _)| n != "fuse.bias")
            .collect();
        views.sort_by(|a, b| a.0.cmp(&b.0));
        let cut = safetensors::serialize(views, meta.metadata().clone()).expect("serialises");
        let err = FoldedNet::from_safetensors(&cut)
            .expect_err("incomplete")
            .to_string();
        assert!(err.contains("fuse.bias"), "{err}");
    }
}
