//! SegNet and FCN-32s/16s/8s (indoor-segmentation-navigation.txt's networks) as
//! [`Model`]s: names, logits at input resolution for 160x120 and odd sizes, FCN's padding
//! and cropping, save/load to identical logits and predictions, a few dozen Adam steps
//! overfitting tiny synthetic scenes, and one epoch through the trainer. Their gradients
//! are checked in `segnet_gradients.rs`.

mod common;
use common::random_images;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use roboloop_perception::Mask;
use roboloop_perception::segnet::layers::{crop_top_left, pad_bottom_right};
use roboloop_perception::segnet::loss::balanced_cross_entropy;
use roboloop_perception::segnet::models::normalize_rgb;
use roboloop_perception::segnet::{
    Adam, Arch, Dataset, Model, ModelConfig, Tensor, synthetic_floor_scene,
};

/// The four new architectures at `width`.
fn seed_configs(width: usize) -> [ModelConfig; 4] {
    [
        ModelConfig::segnet(width),
        ModelConfig::fcn32s(width),
        ModelConfig::fcn16s(width),
        ModelConfig::fcn8s(width),
    ]
}

#[test]
fn names_round_trip_and_configs_validate() {
    for arch in Arch::ALL {
        assert_eq!(Arch::from_name(arch.name()), Some(arch));
        let config = ModelConfig::for_arch(arch, 8);
        assert_eq!(config.arch, arch);
        config.validate().expect("valid");
    }
    let names: Vec<&str> = seed_configs(4).iter().map(|c| c.arch.name()).collect();
    assert_eq!(names, ["segnet", "fcn32s", "fcn16s", "fcn8s"]);
    for mut config in seed_configs(4) {
        config.binary_encoder = true;
        assert!(config.validate().is_err(), "{}", config.arch.name());
        config.binary_encoder = false;
        config.width = 0;
        assert!(config.validate().is_err(), "{}", config.arch.name());
    }
    assert_eq!(Arch::from_name("fcn4s"), None);
}

#[test]
fn logits_are_at_input_resolution_for_160x120_and_odd_sizes() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for config in seed_configs(2) {
        let mut model = Model::new(config, 1).expect("valid");
        for (h, w) in [(120, 160), (37, 53), (17, 16)] {
            let x = random_images(&mut rng, 2, h, w);
            for train in [true, false] {
                let y = model.forward(&x, train);
                assert_eq!(y.shape(), (2, 2, h, w), "{} at {w}x{h}", config.arch.name());
                assert!(y.data.iter().all(|v| v.is_finite()));
            }
            let y = model.forward(&x, true);
            model.params.zero_grad();
            model.backward(&y);
        }
    }
    // The FCNs take any size: pooling 32x after padding.
    let mut fcn = Model::new(ModelConfig::fcn8s(2), 1).expect("valid");
    let x = random_images(&mut rng, 1, 5, 3);
    assert_eq!(fcn.forward(&x, false).shape(), (1, 2, 5, 3));
}

/// FCN pads to a multiple of 32 and crops back: the logits of a 160x120 frame are the
/// top-left of those of the frame zero-padded to 160x128 (bit for bit), and every
/// variant pads 120 to 128 and 53 to 64.
#[test]
fn fcn_crops_the_logits_of_the_zero_padded_input() {
    use roboloop_perception::segnet::models::fcn::Fcn;
    assert_eq!(Fcn::padded_size(120, 160), (128, 160));
    assert_eq!(Fcn::padded_size(37, 53), (64, 64));
    assert_eq!(Fcn::padded_size(32, 33), (32, 64));
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    for config in &seed_configs(2)[1..] {
        let mut model = Model::new(*config, 2).expect("valid");
        let x = random_images(&mut rng, 1, 120, 160);
        let y = model.forward(&x, false);
        let padded = model.forward(&pad_bottom_right(&x, 128, 160), false);
        assert_eq!(padded.shape(), (1, 2, 128, 160));
        assert_eq!(
            crop_top_left(&padded, 120, 160),
            y,
            "{}",
            config.arch.name()
        );
    }
}

#[test]
fn save_and_load_give_identical_logits_and_predictions() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for config in seed_configs(3) {
        let mut model = Model::new(config, 3).expect("valid");
        // A training pass moves the batch-norm running statistics off their defaults.
        model.forward(&random_images(&mut rng, 2, 40, 48), true);
        let bytes = model.to_safetensors().expect("serialises");
        let mut back = Model::from_safetensors(&bytes, Some(&config)).expect("loads");
        assert_eq!(back.config, config);
        assert_eq!(back.params, model.params, "{}", config.arch.name());
        let x = random_images(&mut rng, 1, 120, 160);
        let a = model.forward(&x, false);
        let b = back.forward(&x, false);
        assert!(
            a.data
                .iter()
                .zip(&b.data)
                .all(|(p, q)| p.to_bits() == q.to_bits()),
            "{}: logits differ",
            config.arch.name()
        );
        let frame = synthetic_floor_scene(160, 120, &mut rng);
        let (mut ma, mut mb) = (Mask::default(), Mask::default());
        model
            .predict(&frame.rgb, 160, 120, &mut ma)
            .expect("predicts");
        back.predict(&frame.rgb, 160, 120, &mut mb)
            .expect("predicts");
        assert_eq!((ma.width, ma.height), (160, 120));
        assert_eq!(ma, mb);
        // Another architecture's file is refused.
        let other = ModelConfig::irdc(3);
        assert!(Model::from_safetensors(&bytes, Some(&other)).is_err());
    }
}

/// 40 full-batch Adam steps (learning rate 1e-2) on 3 synthetic 64x48 floor scenes lower
/// the balanced cross-entropy to under a third of its first value (64x48, not smaller:
/// FCN pads it to 64x64, so FCN-32s still has 2x2 scores; at 32x24 it has one per image,
/// a constant mask that cannot fit a horizon).
#[test]
fn forty_adam_steps_overfit_three_tiny_scenes() {
    let (w, h, n) = (64, 48, 3);
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let samples: Vec<_> = (0..n)
        .map(|_| synthetic_floor_scene(w as u32, h as u32, &mut rng))
        .collect();
    let mut x = Tensor::zeros(n, 3, h, w);
    let mut labels = Vec::new();
    for (b, s) in samples.iter().enumerate() {
        normalize_rgb(&s.rgb, w, h, x.item_mut(b));
        labels.extend_from_slice(&s.label.data);
    }
    for config in seed_configs(4) {
        let mut model = Model::new(config, 4).expect("valid");
        let mut adam = Adam::new(&model.params, 1e-2);
        let mut losses = Vec::new();
        for _ in 0..40 {
            let logits = model.forward(&x, true);
            let (loss, grad) = balanced_cross_entropy(&logits, &labels);
            losses.push(loss);
            model.params.zero_grad();
            model.backward(&grad);
            adam.update(&mut model.params);
        }
        let (first, last) = (losses[0], losses[losses.len() - 1]);
        assert!(
            last < first / 3.0,
            "{}: loss {first} -> {last}: {losses:?}",
            config.arch.name()
        );
    }
}

/// The trainer runs them as it runs the others (one short epoch, deterministic).
#[test]
fn the_trainer_trains_them() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let samples = (0..6)
        .map(|_| synthetic_floor_scene(32, 24, &mut rng))
        .collect();
    let data = Dataset::new(32, 24, samples).expect("consistent sizes");
    common::assert_training_is_deterministic(
        &[ModelConfig::segnet(2), ModelConfig::fcn8s(2)],
        &data,
    );
}

/// Parameters at the default width 16 and the time of one 160x120 frame (eval forward
/// through [`Model::forward`], the path `perception: Model(path)` and `roboloop eval`
/// take for these models). A print, not an assertion:
/// `cargo test -p roboloop-perception --release --test segnet_seed_models -- --ignored
/// --nocapture`.
#[test]
#[ignore]
fn print_parameters_and_frame_time_at_width_16() {
    common::print_frame_times(&seed_configs(16), 6, 5);
}
