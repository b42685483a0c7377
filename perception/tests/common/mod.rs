//! Helpers the architecture test files share (`mod common;` in each).

#![allow(dead_code, reason = "each test file uses a part of these")]

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use roboloop_perception::segnet::{
    Augment, Control, Dataset, Model, ModelConfig, Tensor, TrainConfig, train,
};

/// `n` random normalised `3 x h x w` images, values in [-2, 2).
pub fn random_images(rng: &mut ChaCha8Rng, n: usize, h: usize, w: usize) -> Tensor {
    let data = (0..n * 3 * h * w)
        .map(|_| rng.random_range(-2.0..2.0))
        .collect();
    Tensor::from_vec(n, 3, h, w, data)
}

/// Trains each config twice on `data` (6 steps of 3, no augmentation) and asserts that
/// the same seed gives the same weights.
pub fn assert_training_is_deterministic(configs: &[ModelConfig], data: &Dataset) {
    for &config in configs {
        let mut tc = TrainConfig::new(config, 1, 6);
        tc.batch_size = 3;
        tc.augment = Augment::none();
        let run = || {
            train(&tc, data, |_| Control::Continue)
                .expect("training runs")
                .model
        };
        let (a, b) = (run(), run());
        assert_eq!(a.config, config);
        assert_eq!(
            a.params,
            b.params,
            "{}: same seed, same weights",
            config.arch.name()
        );
    }
}

/// Prints each config's parameters and its eval-forward time on one 160x120 frame, the
/// mean of `runs` after a warm-up (a print for `--ignored --nocapture`, not an assertion).
pub fn print_frame_times(configs: &[ModelConfig], seed: u64, runs: u32) {
    let mut rng = <ChaCha8Rng as rand::SeedableRng>::seed_from_u64(seed);
    let x = random_images(&mut rng, 1, 120, 160);
    for &config in configs {
        let mut model = Model::new(config, seed).expect("valid");
        model.forward(&x, false);
        let t = std::time::Instant::now();
        for _ in 0..runs {
            std::hint::black_box(model.forward(&x, false));
        }
        let ms = t.elapsed().as_secs_f64() * 1e3 / f64::from(runs);
        println!(
            "{}: {} parameters, {ms:.1} ms/frame at 160x120 (threads: {})",
            config.arch.name(),
            model.parameter_count(),
            rayon::current_num_threads()
        );
    }
}
