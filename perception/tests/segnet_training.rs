//! Training on procedurally generated floor scenes: a tiny Binary-SegNet lowers its
//! balanced cross-entropy within a few dozen steps (so forward, backward, the loss and
//! Adam fit together), the same seed gives bit-identical weights for 1 and 2 threads, and
//! resuming from an epoch checkpoint reproduces the uninterrupted run bit for bit.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use roboloop_perception::segnet::{
    Augment, Checkpoint, Control, Dataset, LrSchedule, ModelConfig, Progress, TrainConfig,
    synthetic_floor_scene, train,
};

fn scenes(n: usize, w: u32, h: u32, seed: u64) -> Dataset {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let samples = (0..n)
        .map(|_| synthetic_floor_scene(w, h, &mut rng))
        .collect();
    Dataset::new(w, h, samples).expect("consistent sizes")
}

fn bits(m: &roboloop_perception::segnet::Model) -> Vec<u32> {
    m.params
        .params
        .iter()
        .flat_map(|p| p.data.iter().map(|v| v.to_bits()))
        .collect()
}

#[test]
fn a_tiny_binary_segnet_lowers_its_loss() {
    let data = scenes(24, 48, 32, 1);
    let mut config = TrainConfig::new(ModelConfig::binary_segnet(4), 8, 3);
    config.batch_size = 4;
    config.augment = Augment::none();
    let mut losses = Vec::new();
    let trained = train(&config, &data, |p| {
        if let Progress::Step { loss, .. } = p {
            losses.push(loss);
        }
        Control::Continue
    })
    .expect("training runs");
    assert!(losses.len() >= 30, "{} steps", losses.len());
    let first: f32 = losses[..5].iter().sum::<f32>() / 5.0;
    let last: f32 = losses[losses.len() - 5..].iter().sum::<f32>() / 5.0;
    assert!(last < 0.8 * first, "loss {first} -> {last}: {losses:?}");
    assert_eq!(trained.history.len(), 8);
    let iou = trained.history[7]
        .val
        .iou_positive()
        .expect("validation floor pixels");
    assert!(iou > 0.3, "validation IoU {iou}");
}

#[test]
fn same_seed_same_weights_for_one_and_two_threads() {
    let data = scenes(10, 32, 24, 2);
    let mut config = TrainConfig::new(ModelConfig::binary_segnet(4), 2, 5);
    config.batch_size = 3;
    let run = |threads| {
        let mut c = config.clone();
        c.threads = threads;
        train(&c, &data, |_| Control::Continue)
            .expect("trains")
            .model
    };
    let (a, b) = (run(1), run(2));
    assert_eq!(bits(&a), bits(&b));
    let mut other = config.clone();
    other.seed = 6;
    let c = train(&other, &data, |_| Control::Continue)
        .expect("trains")
        .model;
    assert_ne!(bits(&a), bits(&c), "the seed matters");
}

#[test]
fn resuming_from_a_checkpoint_reproduces_the_run() {
    for schedule in [LrSchedule::Constant, LrSchedule::Cosine] {
        resume_reproduces(schedule);
    }
}

fn resume_reproduces(schedule: LrSchedule) {
    let data = scenes(10, 32, 24, 3);
    let mut config = TrainConfig::new(ModelConfig::real_segnet(4), 3, 9);
    config.batch_size = 4;
    config.schedule = schedule;
    let mut saved = None;
    let full = train(&config, &data, |p| {
        if let Progress::Epoch { checkpoint, .. } = p
            && checkpoint.epochs_done == 1
        {
            saved = Some(checkpoint.to_safetensors().expect("serialises"));
        }
        Control::Continue
    })
    .expect("trains");
    let bytes = saved.expect("an epoch-1 checkpoint");
    let mut resumed = config.clone();
    resumed.resume = Some(Checkpoint::from_safetensors(&bytes).expect("loads"));
    let rest = train(&resumed, &data, |_| Control::Continue).expect("resumes");
    assert_eq!(bits(&full.model), bits(&rest.model));
    assert_eq!(full.history, rest.history);
}

#[test]
fn cosine_schedule_anneals_from_the_base_rate_to_zero() {
    let (base, total) = (1e-3f32, 400);
    assert_eq!(LrSchedule::Cosine.rate(base, 0, total), base);
    assert!((LrSchedule::Cosine.rate(base, 200, total) - 0.5 * base).abs() < 1e-9);
    assert!(LrSchedule::Cosine.rate(base, total, total).abs() < 1e-12);
    let rates: Vec<f32> = (0..=total)
        .map(|t| LrSchedule::Cosine.rate(base, t, total))
        .collect();
    assert!(rates.windows(2).all(|w| w[1] <= w[0]), "never rises");
    assert!((0..=total).all(|t| LrSchedule::Constant.rate(base, t, total) == base));
    assert_eq!(LrSchedule::from_name("cosine"), Some(LrSchedule::Cosine));
    assert_eq!(LrSchedule::from_name("step"), None);
    // The schedule changes the weights a run ends with.
    let data = scenes(10, 32, 24, 4);
    let mut config = TrainConfig::new(ModelConfig::binary_segnet(4), 2, 5);
    config.batch_size = 3;
    let run = |c: &TrainConfig| {
        train(c, &data, |_| Control::Continue)
            .expect("trains")
            .model
    };
    let constant = run(&config);
    config.schedule = LrSchedule::Cosine;
    assert_ne!(bits(&constant), bits(&run(&config)));
}

/// The largest change of a trainable value between two models (running statistics move
/// with the data, not with the learning rate).
fn max_trainable_diff(
    a: &roboloop_perception::segnet::Model,
    b: &roboloop_perception::segnet::Model,
) -> f32 {
    a.params
        .params
        .iter()
        .zip(&b.params.params)
        .filter(|(p, _)| p.trainable)
        .flat_map(|(p, q)| p.data.iter().zip(&q.data).map(|(x, y)| (x - y).abs()))
        .fold(0.0, f32::max)
}

/// Fine-tuning: a run started from a trained model's weights (`init`) continues from them,
/// not from the seeded start: with zero epochs the init comes back unchanged, with a tiny
/// rate it stays within a hair of it (a seeded start is far away), and a model of
/// another architecture is refused by name.
#[test]
fn fine_tuning_starts_from_the_given_weights() {
    let data = scenes(10, 32, 24, 5);
    let mut config = TrainConfig::new(ModelConfig::binary_segnet(4), 1, 5);
    config.batch_size = 4;
    let first = train(&config, &data, |_| Control::Continue)
        .expect("trains")
        .model;

    let mut none = config.clone();
    none.epochs = 0;
    none.init = Some(first.clone());
    let same = train(&none, &data, |_| Control::Continue)
        .expect("zero epochs")
        .model;
    assert_eq!(bits(&same), bits(&first), "zero epochs return the init");

    let mut tuned = config.clone();
    tuned.seed = 99;
    tuned.learning_rate = 1e-7;
    tuned.init = Some(first.clone());
    let near = train(&tuned, &data, |_| Control::Continue)
        .expect("fine-tunes")
        .model;
    assert_ne!(bits(&near), bits(&first), "it trained");
    let max_step = max_trainable_diff(&near, &first);
    assert!(max_step < 1e-5, "moved {max_step} from the init at lr 1e-7");
    let mut fresh = tuned.clone();
    fresh.init = None;
    let from_seed = train(&fresh, &data, |_| Control::Continue)
        .expect("trains")
        .model;
    let far = max_trainable_diff(&from_seed, &first);
    assert!(far > 1e-2, "a seeded start is elsewhere ({far})");

    let mut wrong = config.clone();
    wrong.model = ModelConfig::binary_segnet(8);
    wrong.init = Some(first);
    let err = train(&wrong, &data, |_| Control::Continue).expect_err("mismatch");
    assert!(err.to_string().contains("initial model"), "{err}");
}
