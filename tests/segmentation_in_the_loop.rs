//! The learned model in the loop: `roboloop dataset` renders pairs, `train` fits a model,
//! `perception: Model(path)` puts its masks into the navigation pipeline in place of the
//! labels, `mask_iou` scores them, and the shipped floor model still segments freshly
//! rendered frames of a held-out scene.

use std::path::{Path, PathBuf};

use roboloop::tools::dataset::{DatasetOptions, generate, load};
use roboloop::tools::learn::{EvalRow, TrainOptions, run_eval, run_train};
use roboloop_perception::segnet::Arch;
use roboloop_sim::render::BackendChoice;

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("roboloop-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

fn small_dataset(scene: &str, frames: usize, seed: u64, dir: &Path) {
    let options = DatasetOptions {
        frames,
        every: 6,
        frames_per_run: 4,
        seed,
        backend: BackendChoice::Gl,
        ..Default::default()
    };
    let manifest = generate(&[PathBuf::from(scene)], &options, dir, |_| {}).expect("dataset");
    assert_eq!(manifest.frames.len(), frames);
}

#[test]
fn dataset_pairs_round_trip_with_a_run_wise_split() {
    let dir = temp_dir("dataset");
    small_dataset("scenes/mr_scenario2.ron", 44, 0, &dir);
    let loaded = load(&dir).expect("loads");
    assert_eq!(loaded.data.samples.len(), 44);
    assert_eq!((loaded.data.width, loaded.data.height), (160, 120));
    // Four pairs per run (fewer where a run ends early: one of the first nine collides and
    // gives three), 11 runs; run 9 is validation.
    assert_eq!(loaded.validation, vec![33, 34, 35, 36]);
    for s in &loaded.data.samples {
        let floor = s.label.count_positive() as f64 / s.label.data.len() as f64;
        assert!(floor > 0.05 && floor < 1.0, "floor fraction {floor}");
    }
    // Same options, same bytes.
    let again = temp_dir("dataset-again");
    small_dataset("scenes/mr_scenario2.ron", 44, 0, &again);
    for e in &loaded.manifest.frames {
        let a = std::fs::read(dir.join(&e.image)).expect("image");
        let b = std::fs::read(again.join(&e.image)).expect("image");
        assert!(a == b, "{} differs between two identical runs", e.image);
    }
}

#[test]
fn a_trained_model_runs_in_the_loop_deterministically() {
    let dir = temp_dir("train");
    small_dataset("scenes/mr_scenario2.ron", 40, 100, &dir);
    let out = dir.join("tiny.safetensors");
    let options = TrainOptions {
        data: dir.clone(),
        more_data: Vec::new(),
        arch: Arch::BinarySegnet,
        width: 8,
        epochs: 2,
        seed: 1,
        threads: 2,
        batch_size: 4,
        max_steps_per_epoch: Some(6),
        negative_weight: 1.0,
        schedule: roboloop_perception::segnet::LrSchedule::Constant,
        out: out.clone(),
        resume: false,
        init: None,
        learning_rate: 1e-3,
    };
    let trained = run_train(&options).expect("trains");
    assert_eq!(trained.history.len(), 2);
    assert!(roboloop::tools::learn::checkpoint_path(&out).exists());
    let rows = run_eval(std::slice::from_ref(&out), &dir, None).expect("eval");
    assert!(rows[0].iou > 0.0 && rows[0].iou <= 1.0, "{:?}", rows[0]);
    assert!(rows[0].size_bytes > 0 && rows[0].parameters > 0);

    // The scene with the model in the loop, 4 s of it.
    let scene = Path::new("scenes/mr_scenario2.ron");
    let src = std::fs::read_to_string(scene)
        .expect("scene")
        .replace("duration_secs: 60.0", "duration_secs: 4.0")
        .replace(
            "kind: DiffDrive(),",
            &format!("kind: DiffDrive(), perception: Model(path: {:?}),", out),
        );
    let run = || {
        let scenario = roboloop::scenario::parse_str(&src, scene).expect("valid");
        let model = roboloop::engine::model::compile(scenario, scene).expect("compiles");
        let state = roboloop::engine::state::RunState::initial(&model).expect("state");
        roboloop::run::simulate_from(&model, state, BackendChoice::Gl, Vec::new()).expect("runs")
    };
    let (a, trace_a) = run();
    let (b, trace_b) = run();
    assert!(trace_a == trace_b, "two runs with the model differ");
    assert_eq!(a.trace_sha256, b.trace_sha256);
    let iou = a.metrics["mask_iou"];
    assert!((0.0..=1.0).contains(&iou), "mask_iou {iou}");
    // A few optimiser steps cannot match the labels: the loop really ran on the model.
    let labels_run = {
        let src = std::fs::read_to_string(scene)
            .expect("scene")
            .replace("duration_secs: 60.0", "duration_secs: 4.0");
        let scenario = roboloop::scenario::parse_str(&src, scene).expect("valid");
        let model = roboloop::engine::model::compile(scenario, scene).expect("compiles");
        let state = roboloop::engine::state::RunState::initial(&model).expect("state");
        roboloop::run::simulate_from(&model, state, BackendChoice::Gl, Vec::new())
            .expect("runs")
            .0
    };
    assert!(!labels_run.metrics.contains_key("mask_iou"));
    assert_ne!(labels_run.trace_sha256, a.trace_sha256);
}

/// Every architecture `train --arch` takes trains end to end on rendered pairs, is saved,
/// loads as the loop loads it (`load_shared`, `Segmenter`) and is scored by `eval`: the
/// tiny version of each command of the results page's side-by-side tables.
#[test]
fn every_architecture_trains_saves_loads_and_segments_end_to_end() {
    let dir = temp_dir("every-arch");
    small_dataset("scenes/mr_scenario2.ron", 8, 300, &dir);
    for arch in Arch::ALL {
        let out = dir.join(format!("{}.safetensors", arch.name()));
        let options = TrainOptions {
            data: dir.clone(),
            more_data: Vec::new(),
            arch,
            width: 4,
            epochs: 1,
            seed: 2,
            threads: 2,
            batch_size: 2,
            max_steps_per_epoch: Some(2),
            negative_weight: 1.0,
            schedule: roboloop_perception::segnet::LrSchedule::Cosine,
            out: out.clone(),
            resume: false,
            init: None,
            learning_rate: 1e-3,
        };
        let trained = run_train(&options).unwrap_or_else(|e| panic!("{}: {e}", arch.name()));
        assert_eq!(trained.history.len(), 1, "{}", arch.name());
        let rows = run_eval(std::slice::from_ref(&out), &dir, None)
            .unwrap_or_else(|e| panic!("{}: {e}", arch.name()));
        let r = &rows[0];
        assert_eq!(r.arch, arch.name());
        assert_eq!(r.frames, 8);
        assert!((0.0..=1.0).contains(&r.accuracy), "{r:?}");
        assert!(r.parameters > 0 && r.file_bytes > 0, "{r:?}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_missing_or_corrupt_model_file_is_a_clear_error() {
    let scene = Path::new("scenes/mr_scenario2.ron");
    let with = |path: &str| {
        std::fs::read_to_string(scene).expect("scene").replace(
            "kind: DiffDrive(),",
            &format!("kind: DiffDrive(), perception: Model(path: {path:?}),"),
        )
    };
    let missing = roboloop::scenario::parse_str(&with("no/such/model.safetensors"), scene);
    let err = missing.expect_err("missing file").to_string();
    assert!(err.contains("perception.path"), "{err}");

    let dir = temp_dir("corrupt");
    let bad = dir.join("bad.safetensors");
    std::fs::write(&bad, b"not a model").expect("write");
    let scenario =
        roboloop::scenario::parse_str(&with(bad.to_str().expect("utf-8")), scene).expect("valid");
    let err = roboloop::engine::model::compile(scenario, scene)
        .expect_err("corrupt file")
        .to_string();
    assert!(err.contains("bad.safetensors"), "{err}");
}

/// The eval row of `model` on frames rendered now from `scene` with `options`.
fn fresh_eval(model: &str, scene: &str, options: &DatasetOptions, name: &str) -> EvalRow {
    let dir = temp_dir(name);
    generate(&[PathBuf::from(scene)], options, &dir, |_| {}).expect("dataset");
    let mut rows = run_eval(&[PathBuf::from(model)], &dir, None).expect("eval");
    rows.remove(0)
}

/// The shipped floor model, on frames rendered now from the held-out corridor (its
/// layout, carpet and lighting are in no training scene).
#[test]
fn the_shipped_floor_model_segments_a_held_out_scene() {
    let options = DatasetOptions {
        frames: 24,
        every: 10,
        frames_per_run: 6,
        seed: 5000,
        floor_textures: vec![roboloop_sim::TextureKind::Carpet],
        backend: BackendChoice::Gl,
        ..Default::default()
    };
    let r = fresh_eval(
        "assets/models/floor_binary_segnet.safetensors",
        "scenes/mr_corridor.ron",
        &options,
        "heldout",
    );
    assert!(
        r.iou > 0.85,
        "held-out IoU {:.4} (stated floor: 0.85)",
        r.iou
    );
    assert!(r.accuracy > 0.93, "held-out accuracy {:.4}", r.accuracy);
}

/// The shipped workpiece model, on the arm's scan frames rendered now from seeds and a
/// floor texture (carpet) it was not trained on.
#[test]
fn the_shipped_workpiece_model_segments_unseen_placements() {
    let options = DatasetOptions {
        frames: 13,
        frames_per_run: 13,
        seed: 7000,
        floor_textures: vec![roboloop_sim::TextureKind::Carpet],
        backend: BackendChoice::Gl,
        ..Default::default()
    };
    let r = fresh_eval(
        "assets/models/workpiece_binary_segnet.safetensors",
        "scenes/peg_in_hole.ron",
        &options,
        "workpiece",
    );
    assert!(
        r.iou > 0.85,
        "workpiece IoU {:.4} (stated floor: 0.85)",
        r.iou
    );
}

/// The generated-rooms floor model, on frames rendered now from reserved test rooms
/// (never trained on; the stated floor is below the 0.968 IoU measured on 1200 such pairs).
#[test]
fn the_generated_rooms_model_segments_unseen_rooms() {
    let options = DatasetOptions {
        frames: 24,
        every: 12,
        frames_per_run: 12,
        seed: 500,
        randomize: false,
        test_block: true,
        backend: BackendChoice::Gl,
        ..Default::default()
    };
    let r = fresh_eval(
        "assets/models/floor_generated_binary_segnet.safetensors",
        "scenes/gen_rooms.ron",
        &options,
        "gen-rooms",
    );
    assert!(
        r.iou > 0.85,
        "test-room IoU {:.4} (stated floor: 0.85)",
        r.iou
    );
    assert!(r.accuracy > 0.9, "test-room accuracy {:.4}", r.accuracy);
}

/// The generated-roads model, on frames rendered now from reserved test roads (never
/// trained on; the stated floor is below the 0.953 IoU measured on 600 such pairs).
#[test]
fn the_generated_roads_model_segments_unseen_roads() {
    let options = DatasetOptions {
        frames: 16,
        every: 10,
        frames_per_run: 8,
        start_secs: 9.0,
        seed: 500,
        randomize: false,
        test_block: true,
        backend: BackendChoice::Gl,
        ..Default::default()
    };
    let r = fresh_eval(
        "assets/models/road_generated_binary_segnet.safetensors",
        "scenes/gen_roads.ron",
        &options,
        "gen-roads",
    );
    assert!(
        r.iou > 0.90,
        "test-road IoU {:.4} (stated floor: 0.90)",
        r.iou
    );
}

/// Compositing (peg-in-hole-segmentation.txt, Algorithm 1) replaces the background and
/// only the background: the labels stay, foreground pixels stay.
#[test]
fn compositing_replaces_the_background_only() {
    let plain = temp_dir("composite-off");
    let mixed = temp_dir("composite-on");
    let mut options = DatasetOptions {
        frames: 4,
        frames_per_run: 4,
        seed: 3,
        backend: BackendChoice::Gl,
        ..Default::default()
    };
    let scene = [PathBuf::from("scenes/peg_in_hole.ron")];
    generate(&scene, &options, &plain, |_| {}).expect("dataset");
    options.composite = 1.0;
    generate(&scene, &options, &mixed, |_| {}).expect("dataset");
    let read = |d: &Path, f: &str| image::open(d.join(f)).expect("png").into_rgb8();
    let mut changed_background = 0usize;
    for k in 0..4 {
        let (a, b) = (
            read(&plain, &format!("images/{k:06}.png")),
            read(&mixed, &format!("images/{k:06}.png")),
        );
        let la = image::open(plain.join(format!("labels/{k:06}.png")))
            .expect("label")
            .into_luma8();
        let lb = image::open(mixed.join(format!("labels/{k:06}.png")))
            .expect("label")
            .into_luma8();
        assert_eq!(la, lb, "labels must not change");
        for ((pa, pb), l) in a.pixels().zip(b.pixels()).zip(la.pixels()) {
            if l.0[0] != 0 {
                assert_eq!(pa, pb, "a foreground pixel changed");
            } else if pa != pb {
                changed_background += 1;
            }
        }
    }
    assert!(changed_background > 1000, "{changed_background}");
}

#[test]
fn each_shipped_folded_file_is_its_model_folded_bit_for_bit() {
    use roboloop::robots::segmentation::load_shared;
    let models = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/models");
    for name in [
        "floor_binary_segnet",
        "floor_generated_binary_segnet",
        "road_binary_segnet",
        "road_generated_binary_segnet",
        "workpiece_binary_segnet",
    ] {
        let model = load_shared(&models.join(format!("{name}.safetensors"))).expect("model");
        let folded =
            load_shared(&models.join(format!("{name}.folded.safetensors"))).expect("folded");
        assert!(
            model.folded().is_some() && model.folded() == folded.folded(),
            "{name}: the folded file is not the model's folding (re-run roboloop export)"
        );
        assert_eq!(
            (model.config, model.parameters),
            (folded.config, folded.parameters)
        );
        let bytes = std::fs::metadata(&folded.path).expect("file").len();
        assert!(bytes < 150_000, "{name}: {bytes} bytes");
    }
}

/// `perception: Model(.., threshold_logit: t)`: the mask keeps the pixels whose logit
/// difference exceeds `t`, a subset of the argmax's; a graph-run model refuses one by name.
#[test]
fn a_decision_threshold_keeps_a_subset_of_the_argmax_mask() {
    use roboloop::robots::segmentation::{Segmenter, load_shared};
    let model = load_shared(Path::new(
        "assets/models/floor_generated_binary_segnet.folded.safetensors",
    ))
    .expect("model");
    let (w, h) = (160u32, 120u32);
    // A synthetic frame: the property holds for any input.
    let rgba: Vec<u8> = (0..w * h)
        .flat_map(|i| {
            let (x, y) = ((i % w) as u8, (i / w) as u8);
            [x, y.wrapping_mul(2), x ^ y, 255]
        })
        .collect();
    let mut argmax = roboloop_perception::Mask::default();
    let mut sure = roboloop_perception::Mask::default();
    Segmenter::new(&model, w, h)
        .expect("segmenter")
        .segment(&rgba, w, h, &mut argmax)
        .expect("segments");
    Segmenter::new(&model, w, h)
        .expect("segmenter")
        .with_threshold(2.0)
        .segment(&rgba, w, h, &mut sure)
        .expect("segments");
    let count = |m: &roboloop_perception::Mask| m.data.iter().filter(|&&v| v != 0).count();
    assert!(
        argmax.data.iter().zip(&sure.data).all(|(&a, &s)| s <= a),
        "a thresholded pixel that the argmax did not keep"
    );
    assert!(
        count(&sure) < count(&argmax),
        "{} vs {}",
        count(&sure),
        count(&argmax)
    );

    let path = Path::new("scenes/mr_scenario2.ron");
    let src = std::fs::read_to_string(path).expect("scene").replace(
        "kind: DiffDrive",
        "perception: Model(path: \"../assets/models/floor_irdc.safetensors\", threshold_logit: 1.0),\n            kind: DiffDrive",
    );
    let scenario = roboloop::scenario::parse_str(&src, path).expect("valid");
    let err = roboloop::engine::model::compile(scenario, path)
        .expect_err("refused")
        .to_string();
    assert!(err.contains("threshold_logit"), "{err}");
}
