//! IRDC-Net as published (irdc-net-mobile-robot.txt) and DeepLabv3+-lite
//! (peg-in-hole-segmentation.txt) as [`Model`]s: names, the MobileNetV2 block table and
//! its output-stride-16 form, logits at input resolution for 160x120 and odd sizes,
//! IRDC-Net's padding and cropping and bilinear-initialised transposed convolutions,
//! parameter counts, save/load to identical logits and predictions, a few dozen Adam steps
//! overfitting tiny synthetic scenes, and one epoch through the trainer. Their gradients
//! are checked in `segnet_gradients.rs`.

mod common;
use common::random_images;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use roboloop_perception::Mask;
use roboloop_perception::segnet::layers::transposed::bilinear_filter;
use roboloop_perception::segnet::layers::{crop_top_left, pad_bottom_right};
use roboloop_perception::segnet::loss::balanced_cross_entropy;
use roboloop_perception::segnet::models::irdc_net::IrdcNetPaper;
use roboloop_perception::segnet::models::mobilenet::{BLOCKS, MobileNetV2, scaled};
use roboloop_perception::segnet::models::normalize_rgb;
use roboloop_perception::segnet::{
    Adam, Arch, Dataset, Model, ModelConfig, ParamStore, Tensor, synthetic_floor_scene,
};

/// The two architectures at `width`.
fn configs(width: usize) -> [ModelConfig; 2] {
    [
        ModelConfig::irdc_net(width),
        ModelConfig::deeplabv3plus(width),
    ]
}

#[test]
fn names_round_trip_and_configs_validate() {
    let names: Vec<&str> = configs(4).iter().map(|c| c.arch.name()).collect();
    assert_eq!(names, ["irdc_net", "deeplabv3plus"]);
    // After FCN-8s, in this order.
    let at = Arch::ALL
        .iter()
        .position(|a| *a == Arch::Fcn8s)
        .expect("fcn8s");
    assert_eq!(
        Arch::ALL[at + 1..at + 3],
        [Arch::IrdcNet, Arch::DeeplabV3Plus]
    );
    for mut config in configs(4) {
        assert_eq!(Arch::from_name(config.arch.name()), Some(config.arch));
        assert_eq!(ModelConfig::for_arch(config.arch, 4), config);
        config.validate().expect("valid");
        config.binary_encoder = true;
        assert!(config.validate().is_err(), "{}", config.arch.name());
        assert!(Model::new(config, 0).is_err());
        config.binary_encoder = false;
        config.width = 0;
        assert!(config.validate().is_err(), "{}", config.arch.name());
        assert!(Model::new(config, 0).is_err());
    }
    assert_eq!(Arch::from_name("deeplabv3"), None);
}

/// MobileNetV2's table (17 blocks; strides 2 after the stem, then per stage) at x0.5, and
/// at output stride 16 DeepLab's rule: the 160-channel stage's first block loses its stride
/// and keeps rate 1, every block after it is dilated 2.
#[test]
fn mobilenet_v2_blocks_and_the_atrous_output_stride_16() {
    assert_eq!(BLOCKS.iter().map(|b| b.2).sum::<usize>(), 17);
    assert_eq!(
        BLOCKS.map(|b| scaled(b.1, 16)),
        [8, 12, 16, 32, 48, 80, 160]
    );
    let mut ps = ParamStore::default();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let os32 = MobileNetV2::new(&mut ps, &mut rng, 16, 32, &[1, 4]);
    let strides: Vec<usize> = os32.block_geometry.iter().map(|g| g.0).collect();
    assert_eq!(strides, [1, 2, 1, 2, 1, 1, 2, 1, 1, 1, 1, 1, 1, 2, 1, 1, 1]);
    assert!(os32.block_geometry.iter().all(|g| g.1 == 1));
    let os16 = MobileNetV2::new(&mut ps, &mut rng, 16, 16, &[1]);
    let geometry: Vec<(usize, usize)> = os16.block_geometry[13..].to_vec();
    assert_eq!(geometry, [(1, 1), (1, 2), (1, 2), (1, 2)]);
    assert_eq!(os16.block_geometry[..13], os32.block_geometry[..13]);
    // Output strides on a 128 x 160 input: 32 and 16.
    let mut enc = os32;
    let x = random_images(&mut rng, 1, 128, 160);
    let (f, taps) = enc.forward(&mut ps, &x, false);
    assert_eq!(f.shape(), (1, 160, 4, 5));
    assert_eq!(taps[0].shape(), (1, 12, 32, 40));
    assert_eq!(taps[1].shape(), (1, 48, 8, 10));
    let mut enc = os16;
    let (f, taps) = enc.forward(&mut ps, &x, false);
    assert_eq!(f.shape(), (1, 160, 8, 10));
    assert_eq!(taps[0].shape(), (1, 12, 32, 40));
}

#[test]
fn logits_are_at_input_resolution_for_160x120_and_odd_sizes() {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    for config in configs(2) {
        let mut model = Model::new(config, 2).expect("valid");
        for (h, w) in [(120, 160), (37, 53), (17, 16), (5, 3)] {
            let x = random_images(&mut rng, 2, h, w);
            for train in [true, false] {
                let y = model.forward(&x, train);
                assert_eq!(y.shape(), (2, 2, h, w), "{} at {w}x{h}", config.arch.name());
                assert!(y.data.iter().all(|v| v.is_finite()));
            }
            let y = model.forward(&x, true);
            model.params.zero_grad();
            model.backward(&y);
            assert!(
                model
                    .params
                    .params
                    .iter()
                    .all(|p| p.grad.iter().all(|g| g.is_finite()))
            );
        }
    }
}

/// IRDC-Net pads to a multiple of 32 and crops back: the logits of a 160x120 frame are the
/// top-left of those of the frame zero-padded to 160x128, bit for bit.
#[test]
fn irdc_net_crops_the_logits_of_the_zero_padded_input() {
    assert_eq!(IrdcNetPaper::padded_size(120, 160), (128, 160));
    assert_eq!(IrdcNetPaper::padded_size(37, 53), (64, 64));
    assert_eq!(IrdcNetPaper::last_channels(16), 1280);
    assert_eq!(IrdcNetPaper::last_channels(64), 2560);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut model = Model::new(ModelConfig::irdc_net(2), 3).expect("valid");
    let x = random_images(&mut rng, 1, 120, 160);
    let y = model.forward(&x, false);
    let padded = model.forward(&pad_bottom_right(&x, 128, 160), false);
    assert_eq!(padded.shape(), (1, 2, 128, 160));
    assert_eq!(crop_top_left(&padded, 120, 160), y);
}

/// IRDC-Net's two transposed convolutions start as bilinear upsampling (channel to itself,
/// 4x4 and 32x32 kernels) and are trainable.
#[test]
fn irdc_net_upsamplings_start_bilinear_and_learn() {
    let model = Model::new(ModelConfig::irdc_net(4), 4).expect("valid");
    for (name, k) in [("head.up2.weight", 4), ("head.up16.weight", 32)] {
        let p = model.params.find(name).expect(name);
        assert_eq!(p.shape, [2, 2, k, k]);
        assert!(p.trainable);
        let filt = bilinear_filter(k);
        assert_eq!(&p.data[..k * k], &filt[..]);
        assert!(p.data[k * k..3 * k * k].iter().all(|v| *v == 0.0));
        assert_eq!(&p.data[3 * k * k..], &filt[..]);
    }
}

/// Trainable parameters (weights, biases, batch-norm scales and shifts) at width 16, the
/// default. IRDC-Net 691,268: the stem and 17 blocks 477,088, the 1280-channel layer
/// 207,360 (204,800 weights), the scores 2,562 + 98, the transposed convolutions 64 +
/// 4,096. DeepLabv3+-lite 876,490: the same stem and blocks 477,088, the ASPP 318,208 (its
/// three 3x3 atrous branches 276,864), the decoder 81,194.
#[test]
fn parameter_counts_at_width_16() {
    let counts: Vec<usize> = configs(16)
        .iter()
        .map(|c| Model::new(*c, 0).expect("valid").parameter_count())
        .collect();
    assert_eq!(counts, [691_268, 876_490], "irdc_net, deeplabv3plus");
}

#[test]
fn save_and_load_give_identical_logits_and_predictions() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for config in configs(3) {
        let mut model = Model::new(config, 5).expect("valid");
        model.forward(&random_images(&mut rng, 2, 40, 48), true);
        let bytes = model.to_safetensors().expect("serialises");
        let mut back = Model::from_safetensors(&bytes, Some(&config)).expect("loads");
        assert_eq!(back.config, config);
        assert_eq!(back.params, model.params, "{}", config.arch.name());
        let x = random_images(&mut rng, 1, 120, 160);
        let (a, b) = (model.forward(&x, false), back.forward(&x, false));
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
        assert!(model.predict(&[], 0, 0, &mut ma).is_err(), "an empty frame");
        assert!(model.predict(&frame.rgb, 100, 120, &mut ma).is_err());
        for other in [ModelConfig::irdc(3), ModelConfig::fcn16s(3)] {
            assert!(Model::from_safetensors(&bytes, Some(&other)).is_err());
        }
    }
    let a = Model::new(ModelConfig::irdc_net(3), 5).expect("valid");
    let bytes = a.to_safetensors().expect("serialises");
    assert!(Model::from_safetensors(&bytes, Some(&ModelConfig::deeplabv3plus(3))).is_err());
}

/// 40 full-batch Adam steps (learning rate 1e-2) on 3 synthetic 64x48 floor scenes lower
/// the balanced cross-entropy (IRDC-Net's Eq. 1) to under a third of its first value.
#[test]
fn forty_adam_steps_overfit_three_tiny_scenes() {
    let (w, h, n) = (64, 48, 3);
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let samples: Vec<_> = (0..n)
        .map(|_| synthetic_floor_scene(w as u32, h as u32, &mut rng))
        .collect();
    let mut x = Tensor::zeros(n, 3, h, w);
    let mut labels = Vec::new();
    for (b, s) in samples.iter().enumerate() {
        normalize_rgb(&s.rgb, w, h, x.item_mut(b));
        labels.extend_from_slice(&s.label.data);
    }
    for config in configs(4) {
        let mut model = Model::new(config, 6).expect("valid");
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
        eprintln!("{}: loss {first} -> {last}", config.arch.name());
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
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let samples = (0..6)
        .map(|_| synthetic_floor_scene(32, 24, &mut rng))
        .collect();
    let data = Dataset::new(32, 24, samples).expect("consistent sizes");
    common::assert_training_is_deterministic(&configs(2), &data);
}

/// Parameters at the default width 16 and the time of one 160x120 frame (eval forward
/// through [`Model::forward`], the path `perception: Model(path)` and `roboloop eval`
/// take for these models). A print, not an assertion:
/// `RAYON_NUM_THREADS=1 cargo test -p roboloop-perception --release --test
/// segnet_irdc_deeplab -- --ignored --nocapture`.
#[test]
#[ignore]
fn print_parameters_and_frame_time_at_width_16() {
    common::print_frame_times(&configs(16), 8, 10);
}
