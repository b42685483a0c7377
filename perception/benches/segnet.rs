//! Binary-SegNet inference costs on one core.
//!
//! - `binary_conv_3x3_128_to_128_at_30x40`: one binary convolution (sign thresholds out)
//!   on each kernel path this CPU has, against the same layer in f32 (im2col + gemm, and
//!   im2col + axpy).
//! - `xor_popcount_ceiling`: the XOR-popcount kernel of each path on one long stream (one
//!   pixel of 128 words against 16 channels of weights, 17 KB in L1): the rate a path reaches
//!   without per-pixel work, against which the layer's rate above is read. Both groups
//!   report word popcounts per second (one word: 64 bits XORed and counted).
//! - `frame_160x120`: a whole frame through the engine for Binary-SegNet (binary encoder
//!   and decoder), Binary-SegNet with a real encoder (the paper's binary decoder only), the
//!   real-valued twin (same engine, f32 convolutions with batch norm folded, gemm), and the
//!   IRDC-like baseline through the training graph's eval pass (unfused: its own batch-norm
//!   passes and allocations).
//! - `train_step_8x3x120x160`: one Adam step of Binary-SegNet (forward, balanced
//!   cross-entropy, backward, update) on a batch of 8 frames, on all cores (rayon).
//! - At the end, for widths 16, 24 and 32, medians of a timing loop that interleaves the
//!   variants frame by frame (each frame finds caches filled by the others, as in the
//!   closed loop), then of each variant run back to back (hot caches: the twin's ~1-3 MB
//!   of f32 weights stay in L2), and the ratios, printed.
//!
//! Weights are random (latency does not depend on them). Width 16 unless stated.
//! Run: `CARGO_TARGET_DIR=target-perception cargo bench -p roboloop-perception --bench segnet`

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use roboloop_perception::Mask;
use roboloop_perception::segnet::engine::bits::{BinConv, Packed};
use roboloop_perception::segnet::engine::fold::{FoldedConv, FoldedKind};
use roboloop_perception::segnet::engine::real::{Backend, RealConv};
use roboloop_perception::segnet::{
    Engine, FoldedNet, KernelPath, Model, ModelConfig, synthetic_floor_scene,
};

const W: u32 = 160;
const H: u32 = 120;
const WIDTH: usize = 16;

fn layer(binary: bool, rng: &mut ChaCha8Rng) -> FoldedConv {
    let (c, k) = (128, 3);
    let n = c * c * k * k;
    let kind = if binary {
        FoldedKind::Binary {
            signs: (0..n)
                .map(|_| if rng.random_bool(0.5) { 1 } else { -1 })
                .collect(),
            scale: (0..c).map(|_| rng.random_range(0.5..1.5)).collect(),
            bias: (0..c).map(|_| rng.random_range(-20.0..20.0)).collect(),
        }
    } else {
        FoldedKind::Real {
            weight: (0..n).map(|_| rng.random_range(-0.1..0.1)).collect(),
            bias: vec![0.0; c],
        }
    };
    FoldedConv {
        cin: c,
        cout: c,
        k,
        stride: 1,
        pad: 1,
        kind,
    }
}

fn conv_layer(c: &mut Criterion) {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let (h, w) = (30, 40);
    let x: Vec<f32> = (0..128 * h * w)
        .map(|_| rng.random_range(-1.0..1.0))
        .collect();
    let mut g = c.benchmark_group("binary_conv_3x3_128_to_128_at_30x40");
    // 9 taps x 2 words of 128 input channels, against 128 output channels, per pixel.
    g.throughput(Throughput::Elements((h * w * 18 * 128) as u64));
    let bin = layer(true, &mut rng);
    let mut packed = Packed::new(128, h, w, 1);
    packed.pack_from(&x, &mut vec![0; w]);
    let mut out = Packed::new(128, h, w, 1);
    for path in KernelPath::ALL.into_iter().filter(|p| p.is_available()) {
        let mut conv = BinConv::new(&bin, h, w).expect("binary");
        g.bench_function(path.name(), |b| {
            b.iter(|| conv.run_bits(path, black_box(&packed), &mut out))
        });
    }
    let real = layer(false, &mut rng);
    let mut y = vec![0.0; 128 * h * w];
    for (name, backend) in [
        ("f32_im2col_gemm", Backend::Gemm),
        ("f32_im2col_axpy", Backend::Direct),
    ] {
        let mut conv = RealConv::new(&real, h, w, backend).expect("real");
        g.bench_function(name, |b| b.iter(|| conv.run(black_box(&x), &mut y)));
    }
    g.finish();
}

fn popcount_ceiling(c: &mut Criterion) {
    use roboloop_perception::segnet::engine::simd::{Fields, xor_popcount_fields};
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let (words, cout) = (128, 16);
    let src: Vec<u64> = (0..words).map(|_| rng.random()).collect();
    let weights: Vec<u64> = (0..words * cout).map(|_| rng.random()).collect();
    let f = Fields {
        n: 1,
        px_stride: 0,
        segs: 1,
        seg_stride: 0,
        seg_len: words,
    };
    let mut pops = vec![0u32; cout];
    let mut g = c.benchmark_group("xor_popcount_ceiling");
    g.throughput(Throughput::Elements((words * cout) as u64));
    for path in KernelPath::ALL.into_iter().filter(|p| p.is_available()) {
        g.bench_function(path.name(), |b| {
            b.iter(|| xor_popcount_fields(path, black_box(&src), f, &weights, cout, &mut pops))
        });
    }
    g.finish();
}

struct Frames {
    rgb: Vec<u8>,
    binary: Engine,
    binary_decoder: Engine,
    twin: Engine,
    irdc: Model,
}

fn frames(width: usize) -> Frames {
    let scene = synthetic_floor_scene(W, H, &mut ChaCha8Rng::seed_from_u64(2));
    let engine = |config: ModelConfig| {
        let model = Model::new(config, 3).expect("valid");
        let net = FoldedNet::from_model(&model).expect("segnet");
        Engine::new(&net, W, H, KernelPath::detect()).expect("engine")
    };
    Frames {
        rgb: scene.rgb,
        binary: engine(ModelConfig::binary_segnet(width)),
        binary_decoder: engine(ModelConfig {
            binary_encoder: false,
            ..ModelConfig::binary_segnet(width)
        }),
        twin: engine(ModelConfig::real_segnet(width)),
        irdc: Model::new(ModelConfig::irdc(width), 3).expect("valid"),
    }
}

fn whole_frame(c: &mut Criterion) {
    let mut f = frames(WIDTH);
    let mut mask = Mask::new(W, H);
    let mut g = c.benchmark_group("frame_160x120");
    let name = format!("binary_segnet_engine_{}", f.binary.path().name());
    g.bench_function(&name, |b| {
        b.iter(|| f.binary.segment(black_box(&f.rgb), W, H, &mut mask))
    });
    g.bench_function("binary_decoder_only_engine", |b| {
        b.iter(|| f.binary_decoder.segment(black_box(&f.rgb), W, H, &mut mask))
    });
    g.bench_function("real_twin_engine_gemm", |b| {
        b.iter(|| f.twin.segment(black_box(&f.rgb), W, H, &mut mask))
    });
    g.bench_function("irdc_eval_forward", |b| {
        b.iter(|| f.irdc.predict(black_box(&f.rgb), W, H, &mut mask))
    });
    g.finish();
}

fn train_step(c: &mut Criterion) {
    use roboloop_perception::segnet::loss::balanced_cross_entropy;
    use roboloop_perception::segnet::models::normalize_rgb;
    use roboloop_perception::segnet::{Adam, Tensor};
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let (w, h) = (W as usize, H as usize);
    let mut x = Tensor::zeros(8, 3, h, w);
    let mut labels = Vec::new();
    for b in 0..8 {
        let s = synthetic_floor_scene(W, H, &mut rng);
        normalize_rgb(&s.rgb, w, h, x.item_mut(b));
        labels.extend_from_slice(&s.label.data);
    }
    let mut g = c.benchmark_group("train_step_8x3x120x160");
    g.sample_size(10);
    for config in [
        ModelConfig::binary_segnet(WIDTH),
        ModelConfig::real_segnet(WIDTH),
    ] {
        let mut model = Model::new(config, 5).expect("valid");
        let mut adam = Adam::new(&model.params, 1e-3);
        g.bench_function(config.arch.name(), |b| {
            b.iter(|| {
                let logits = model.forward(&x, true);
                let (_, grad) = balanced_cross_entropy(&logits, &labels);
                model.params.zero_grad();
                model.backward(&grad);
                adam.update(&mut model.params);
            })
        });
    }
    g.finish();
}

/// Median ms per call of each closure, timed interleaved (one call of each in turn), so
/// that load from other processes hits every variant alike.
fn interleaved_medians(runs: &mut [&mut dyn FnMut()]) -> Vec<f64> {
    for _ in 0..20 {
        runs.iter_mut().for_each(|r| r());
    }
    let mut times = vec![Vec::new(); runs.len()];
    for _ in 0..300 {
        for (r, t) in runs.iter_mut().zip(&mut times) {
            let s = Instant::now();
            r();
            t.push(s.elapsed().as_secs_f64() * 1e3);
        }
    }
    times
        .iter_mut()
        .map(|t| {
            t.sort_by(f64::total_cmp);
            t[t.len() / 2]
        })
        .collect()
}

/// Median ms per call of one closure, run back to back (caches hot for it alone).
fn hot_median(run: &mut dyn FnMut()) -> f64 {
    interleaved_medians(&mut [run])[0]
}

fn ratios(_: &mut Criterion) {
    for width in [16, 24, 32] {
        let mut f = frames(width);
        let mut m = [
            Mask::new(W, H),
            Mask::new(W, H),
            Mask::new(W, H),
            Mask::new(W, H),
        ];
        let [m0, m1, m2, m3] = &mut m;
        let rgb = f.rgb.clone();
        let path = f.binary.path().name();
        let mut runs: [&mut dyn FnMut(); 4] = [
            &mut || f.binary.segment(&rgb, W, H, m0).expect("ok"),
            &mut || f.binary_decoder.segment(&rgb, W, H, m1).expect("ok"),
            &mut || f.twin.segment(&rgb, W, H, m2).expect("ok"),
            &mut || f.irdc.predict(&rgb, W, H, m3).expect("ok"),
        ];
        let cold = interleaved_medians(&mut runs);
        let hot: Vec<f64> = runs.iter_mut().map(|r| hot_median(*r)).collect();
        println!(
            "\nmedian ms per 160x120 frame, one thread, width {width}: interleaved | back to back"
        );
        let names = [
            format!("binary_segnet (engine, {path})"),
            "binary decoder only (engine)".to_owned(),
            "real twin (engine, gemm)".to_owned(),
            "irdc (eval forward, unfused)".to_owned(),
        ];
        for (i, name) in names.iter().enumerate() {
            let ratio = if i == 0 {
                String::new()
            } else {
                format!(
                    "  -> binary {:.2}x | {:.2}x faster",
                    cold[i] / cold[0],
                    hot[i] / hot[0]
                )
            };
            println!("  {name:<32} {:7.3} | {:7.3} ms{ratio}", cold[i], hot[i]);
        }
    }
}

fn config() -> Criterion {
    Criterion::default()
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2))
        .sample_size(30)
}

criterion_group! {
    name = benches;
    config = config();
    targets = conv_layer, popcount_ceiling, whole_frame, train_step, ratios
}
criterion_main!(benches);
