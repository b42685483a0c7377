//! EDRSNet (edrsnet-uav-road-following.txt) as a [`Model`]: logits at input resolution
//! for 128x96, 160x120 and odd sizes, the training-only edge head, save/load to identical
//! logits and predictions, its parameter count, the edge target on known masks, a few
//! dozen Adam steps on its edge-aware loss overfitting tiny synthetic scenes, and the
//! trainer picking that loss by default. Its gradients are checked in
//! `segnet_gradients.rs`, its loss's in `loss.rs`.

mod common;
use common::random_images;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use roboloop_perception::Mask;
use roboloop_perception::segnet::loss::{
    EDGE_RADIUS, LossKind, balanced_cross_entropy, edge_aware_loss, edge_target,
};
use roboloop_perception::segnet::models::normalize_rgb;
use roboloop_perception::segnet::{
    Adam, Arch, Augment, Control, Dataset, Model, ModelConfig, Tensor, TrainConfig,
    synthetic_floor_scene, train,
};

#[test]
fn name_config_and_arch_list() {
    assert_eq!(Arch::Edrsnet.name(), "edrsnet");
    assert_eq!(Arch::from_name("edrsnet"), Some(Arch::Edrsnet));
    assert!(Arch::ALL.contains(&Arch::Edrsnet));
    let config = ModelConfig::edrsnet(16);
    assert_eq!(ModelConfig::for_arch(Arch::Edrsnet, 16), config);
    config.validate().expect("valid");
    let mut bad = config;
    bad.binary_encoder = true;
    assert!(bad.validate().is_err());
    bad = ModelConfig::edrsnet(0);
    assert!(bad.validate().is_err());
    assert!(Model::new(bad, 0).is_err());
}

/// `[n, 2, h, w]` logits for the road frames (128x96, 160x120), odd sizes and a tiny
/// one; the edge logits, of the same shape, exist after a training pass only.
#[test]
fn logits_at_input_resolution_and_the_edge_head_only_in_training() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut model = Model::new(ModelConfig::edrsnet(2), 1).expect("valid");
    for (h, w) in [(96, 128), (120, 160), (37, 53), (17, 16), (3, 5)] {
        let x = random_images(&mut rng, 2, h, w);
        let y = model.forward(&x, false);
        assert_eq!(y.shape(), (2, 2, h, w), "eval at {w}x{h}");
        assert!(y.data.iter().all(|v| v.is_finite()));
        assert!(model.edge_logits().is_none(), "no edge head in inference");
        let y = model.forward(&x, true);
        assert_eq!(y.shape(), (2, 2, h, w), "train at {w}x{h}");
        let edge = model.edge_logits().expect("edge head in training").clone();
        assert_eq!(edge.shape(), (2, 2, h, w));
        assert!(edge.data.iter().all(|v| v.is_finite()));
        model.params.zero_grad();
        model.backward(&y);
        model.params.zero_grad();
        model.backward_with_edge(&y, &edge).expect("edge gradient");
        // A gradient of the wrong shape is an error, not a panic.
        let wrong = Tensor::zeros(2, 2, h + 1, w);
        assert!(model.backward_with_edge(&y, &wrong).is_err());
    }
    // No edge logits after an evaluation pass, and none in other models.
    let x = random_images(&mut rng, 1, 24, 32);
    let y = model.forward(&x, false);
    assert!(model.backward_with_edge(&y, &y).is_err());
    let mut fcn = Model::new(ModelConfig::fcn8s(2), 1).expect("valid");
    let y = fcn.forward(&x, true);
    assert!(fcn.edge_logits().is_none());
    assert!(fcn.backward_with_edge(&y, &y).is_err());
}

/// The edge head is used only in training: changing its weights changes no inference
/// logit (bit for bit), and evaluation passes write no state.
#[test]
fn the_edge_head_does_not_touch_inference() {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let x = random_images(&mut rng, 1, 96, 128);
    let mut a = Model::new(ModelConfig::edrsnet(4), 2).expect("valid");
    a.forward(&random_images(&mut rng, 2, 96, 128), true);
    let mut b = a.clone();
    let mut touched = 0;
    for p in &mut b.params.params {
        if p.name.starts_with("edge_head.") {
            p.data.iter_mut().for_each(|v| *v = 5.0 * *v + 1.0);
            touched += 1;
        }
    }
    assert_eq!(touched, 2, "edge head weight and bias");
    let ya = a.forward(&x, false);
    assert_eq!(b.forward(&x, false), ya);
    assert_eq!(a.forward(&x, false), ya, "evaluation writes no state");
}

#[test]
fn save_and_load_give_identical_logits_and_predictions() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let config = ModelConfig::edrsnet(3);
    let mut model = Model::new(config, 3).expect("valid");
    // A training pass moves the batch-norm running statistics off their defaults.
    model.forward(&random_images(&mut rng, 2, 48, 64), true);
    let bytes = model.to_safetensors().expect("serialises");
    let mut back = Model::from_safetensors(&bytes, Some(&config)).expect("loads");
    assert_eq!(back.config, config);
    assert_eq!(back.params, model.params);
    assert!(back.params.find("edge_head.score.conv.weight").is_some());
    let x = random_images(&mut rng, 1, 96, 128);
    let (a, b) = (model.forward(&x, false), back.forward(&x, false));
    assert!(
        a.data
            .iter()
            .zip(&b.data)
            .all(|(p, q)| p.to_bits() == q.to_bits()),
        "logits differ"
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
    // Another architecture or width is refused, and a short frame is an error.
    assert!(Model::from_safetensors(&bytes, Some(&ModelConfig::irdc(3))).is_err());
    assert!(Model::from_safetensors(&bytes, Some(&ModelConfig::edrsnet(4))).is_err());
    assert!(model.predict(&frame.rgb[1..], 160, 120, &mut ma).is_err());
}

/// The parameter count and the convolutions' multiply-adds at the default width 16, and
/// at width 32 (the paper's channels: MDM 64, main branch 512, edge branch 128).
#[test]
fn parameter_count_and_multiply_adds() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let x = random_images(&mut rng, 1, 96, 128);
    let mut m16 = Model::new(ModelConfig::edrsnet(16), 4).expect("valid");
    assert_eq!(m16.parameter_count(), 669_260);
    m16.forward(&x, false);
    let macs = m16.edrsnet().expect("edrsnet").last_forward_macs();
    assert_eq!(macs, 23_891_968, "23.9 M at 128x96");
    // A training pass adds the edge head: 1x1, 64 -> 2 channels on the 16x12 map.
    m16.forward(&x, true);
    let with_edge = m16.edrsnet().expect("edrsnet").last_forward_macs();
    assert_eq!(with_edge - macs, 64 * 2 * 16 * 12);
    let m32 = Model::new(ModelConfig::edrsnet(32), 4).expect("valid");
    assert_eq!(m32.parameter_count(), 2_666_388);
}

fn dilate3x3(mask: &[u8], w: usize, h: usize) -> Vec<u8> {
    let mut out = vec![0; mask.len()];
    for y in 0..h {
        for x in 0..w {
            let mut any = false;
            for yy in y.saturating_sub(1)..(y + 2).min(h) {
                for xx in x.saturating_sub(1)..(x + 2).min(w) {
                    any |= mask[yy * w + xx] != 0;
                }
            }
            out[y * w + x] = u8::from(any);
        }
    }
    out
}

/// The edge target on known masks: a vertical road boundary, one road pixel, uniform
/// masks; and radius 2 (the loss's) is radius 1 (the Laplacian's support) dilated by
/// 3x3, as the paper dilates its Laplacian edge label.
#[test]
fn edge_target_on_known_masks() {
    // 6x5, road in columns 0 and 1.
    let (w, h) = (6, 5);
    let road: Vec<u8> = (0..w * h).map(|i| u8::from(i % w < 2)).collect();
    let cols = |e: &[u8]| -> Vec<usize> { (0..w).filter(|&x| e[x] != 0).collect() };
    let r1 = edge_target(&road, w, h, 1).expect("valid");
    let r2 = edge_target(&road, w, h, 2).expect("valid");
    assert_eq!(cols(&r1), [1, 2]);
    assert_eq!(cols(&r2), [0, 1, 2, 3]);
    for y in 1..h {
        assert_eq!(r1[y * w..(y + 1) * w], r1[..w], "every row alike");
    }
    // One road pixel at (2, 2) of 5x5: the 3x3 block around it at radius 1.
    let mut dot = vec![0u8; 25];
    dot[12] = 255;
    let e = edge_target(&dot, 5, 5, 1).expect("valid");
    #[rustfmt::skip]
    let want = [
        0, 0, 0, 0, 0,
        0, 1, 1, 1, 0,
        0, 1, 1, 1, 0,
        0, 1, 1, 1, 0,
        0, 0, 0, 0, 0,
    ];
    assert_eq!(e, want);
    assert_eq!(edge_target(&dot, 5, 5, 2).expect("valid"), vec![1; 25]);
    // Uniform masks have no edges; the image border is no boundary.
    assert_eq!(edge_target(&[0; 12], 4, 3, 2).expect("valid"), vec![0; 12]);
    assert_eq!(edge_target(&[1; 12], 4, 3, 2).expect("valid"), vec![0; 12]);
    // Two masks in one call: each on its own.
    let both: Vec<u8> = road.iter().chain(&road).copied().collect();
    let e2 = edge_target(&both, w, h, EDGE_RADIUS).expect("valid");
    assert_eq!(e2[..w * h], r2[..]);
    assert_eq!(e2[w * h..], r2[..]);
    // Radius 2 = radius 1 dilated by 3x3, on random masks.
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for _ in 0..20 {
        let (w, h) = (rng.random_range(1..12), rng.random_range(1..12));
        let m: Vec<u8> = (0..w * h).map(|_| u8::from(rng.random_bool(0.3))).collect();
        let r1 = edge_target(&m, w, h, 1).expect("valid");
        let r2 = edge_target(&m, w, h, 2).expect("valid");
        assert_eq!(r2, dilate3x3(&r1, w, h), "{w}x{h}");
    }
}

fn tiny_scenes(n: usize, w: usize, h: usize, seed: u64) -> (Tensor, Vec<u8>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut x = Tensor::zeros(n, 3, h, w);
    let mut labels = Vec::new();
    for b in 0..n {
        let s = synthetic_floor_scene(w as u32, h as u32, &mut rng);
        normalize_rgb(&s.rgb, w, h, x.item_mut(b));
        labels.extend_from_slice(&s.label.data);
    }
    (x, labels)
}

/// 40 full-batch Adam steps (learning rate 1e-2) on 3 synthetic 64x48 scenes with the
/// edge-aware loss: the total, its segmentation term and its edge term all fall, and the
/// segmentation's balanced cross-entropy (not what is minimised) falls too.
#[test]
fn forty_adam_steps_on_the_edge_aware_loss_overfit_three_tiny_scenes() {
    let (x, labels) = tiny_scenes(3, 64, 48, 6);
    let mut model = Model::new(ModelConfig::edrsnet(4), 6).expect("valid");
    let mut adam = Adam::new(&model.params, 1e-2);
    let mut history = Vec::new();
    for _ in 0..40 {
        let logits = model.forward(&x, true);
        let edge = model.edge_logits().expect("training pass");
        let l = edge_aware_loss(&logits, edge, &labels).expect("shapes agree");
        let bce = balanced_cross_entropy(&logits, &labels).0;
        history.push((l.loss, l.segmentation, l.edge, bce));
        model.params.zero_grad();
        model
            .backward_with_edge(&l.dlogits, &l.dedge)
            .expect("edge gradient");
        adam.update(&mut model.params);
    }
    let (first, last) = (history[0], history[history.len() - 1]);
    println!("first {first:?}, last {last:?}");
    assert!(last.0 < first.0 / 3.0, "total {history:?}");
    assert!(last.1 < first.1 / 3.0, "segmentation {history:?}");
    assert!(last.2 < first.2 / 2.0, "edge {history:?}");
    assert!(last.3 < first.3 / 3.0, "cross-entropy {history:?}");
}

/// `train()` trains EDRSNet with the edge-aware loss by default (the same seed gives
/// the same weights; balanced cross-entropy gives others); the edge-aware loss is refused
/// for a model without an edge head, and with a negative-class weight.
#[test]
fn the_trainer_uses_the_edge_aware_loss_by_default() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let samples = (0..6)
        .map(|_| synthetic_floor_scene(32, 24, &mut rng))
        .collect();
    let data = Dataset::new(32, 24, samples).expect("consistent sizes");
    let config = ModelConfig::edrsnet(2);
    let mut tc = TrainConfig::new(config, 1, 7);
    tc.batch_size = 3;
    tc.augment = Augment::none();
    assert_eq!(tc.loss, None);
    assert_eq!(tc.loss_kind(), LossKind::EdgeAware);
    let run = |tc: &TrainConfig| {
        train(tc, &data, |_| Control::Continue)
            .expect("training runs")
            .model
    };
    let (a, b) = (run(&tc), run(&tc));
    assert_eq!(a.config, config);
    assert_eq!(a.params, b.params, "same seed, same weights");
    let mut explicit = tc.clone();
    explicit.loss = Some(LossKind::EdgeAware);
    assert_eq!(run(&explicit).params, a.params);
    let mut bce = tc.clone();
    bce.loss = Some(LossKind::BalancedCrossEntropy);
    assert_ne!(run(&bce).params, a.params);
    // Refusals.
    let mut fcn = TrainConfig::new(ModelConfig::fcn8s(2), 1, 7);
    assert_eq!(fcn.loss_kind(), LossKind::BalancedCrossEntropy);
    fcn.loss = Some(LossKind::EdgeAware);
    assert!(train(&fcn, &data, |_| Control::Continue).is_err());
    let mut weighted = tc.clone();
    weighted.negative_weight = 2.0;
    assert!(train(&weighted, &data, |_| Control::Continue).is_err());
}

/// Parameters, multiply-adds and the time of one frame at width 16 (eval forward through
/// [`Model::forward`], the path `perception: Model(path)` and `roboloop eval` take), one
/// thread. A print, not an assertion:
/// `cargo test -p roboloop-perception --release --test segnet_edrsnet -- --ignored
/// --nocapture`.
#[test]
#[ignore]
fn print_parameters_macs_and_frame_time_at_width_16() {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("pool");
    pool.install(|| {
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        let mut model = Model::new(ModelConfig::edrsnet(16), 8).expect("valid");
        for (w, h) in [(128, 96), (160, 120)] {
            let x = random_images(&mut rng, 1, h, w);
            model.forward(&x, false);
            let macs = model.edrsnet().expect("edrsnet").last_forward_macs();
            let runs = 20;
            let mut times = Vec::new();
            for _ in 0..runs {
                let t = std::time::Instant::now();
                std::hint::black_box(model.forward(&x, false));
                times.push(t.elapsed().as_secs_f64() * 1e3);
            }
            times.sort_by(f64::total_cmp);
            println!(
                "edrsnet w16 {w}x{h}: {} parameters, {:.1} M MACs, {:.2} ms/frame median \
                 ({:.2} min, {:.2} max, threads: {})",
                model.parameter_count(),
                macs as f64 / 1e6,
                times[runs / 2],
                times[0],
                times[runs - 1],
                rayon::current_num_threads()
            );
        }
    });
}
