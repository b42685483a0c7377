//! Same scenario + seed -> bit-identical `trace.csv`: within one process, across two
//! processes, and after a snapshot/restore in the middle of a run. A committed golden
//! digest per shipped scenario catches unintended changes to physics or control, and a
//! stated outcome per shipped scenario (success, key metrics within bounds) checks that
//! what a digest pins down is still a run that does its job.
//!
//! Re-blessing the goldens: when a change is *meant* to alter the simulation (new physics
//! settings, a controller change, a rapier upgrade), run
//! `ROBOLOOP_BLESS=1 cargo test --test determinism` and commit the updated
//! `tests/data/golden/*.sha256` together with the change, saying why in the commit.
//! The digests hold for this build on x86_64 Linux (rapier's `enhanced-determinism`
//! makes them portable across such machines; other architectures are not checked). For
//! scenarios whose control depends on the camera (`mr_scenario2`), they also hold only for
//! the render backend and adapter they were blessed on: GL on Mesa llvmpipe.

use std::path::Path;
use std::process::Command;

use roboloop::engine::state::RunState;

const GL: roboloop_sim::render::BackendChoice = roboloop_sim::render::BackendChoice::Gl;

fn model(scene: &str, seed: Option<u64>) -> roboloop::Model {
    roboloop::prepare(Path::new(scene), seed).expect("scenario loads")
}

/// Runs on the GL backend: a camera-driven scenario's trace depends on the rendered labels,
/// which are byte-identical on one backend and adapter, not across them.
fn trace_of(model: &roboloop::Model) -> (Vec<u8>, roboloop::Report) {
    let state = RunState::initial(model).expect("initial state");
    let (report, bytes) = roboloop::run::simulate_from(model, state, GL, Vec::new()).expect("run");
    (bytes, report)
}

#[test]
fn same_seed_twice_in_one_process_is_bit_identical() {
    let m = model("scenes/mr_go_to_goal.ron", None);
    let (a, ra) = trace_of(&m);
    let (b, rb) = trace_of(&m);
    assert!(a.len() > 10_000, "trace too short to mean anything");
    assert!(a == b, "traces differ");
    assert_eq!(ra.trace_sha256, rb.trace_sha256);
}

#[test]
fn the_seed_drives_the_randomisation_and_only_the_seed() {
    let poses = |seed| {
        model("scenes/mr_go_to_goal.ron", Some(seed))
            .objects
            .iter()
            .map(|o| o.world_from_object)
            .collect::<Vec<_>>()
    };
    assert_eq!(poses(1), poses(1));
    assert_ne!(
        poses(1),
        poses(2),
        "obstacle jitter must depend on the seed"
    );
}

#[test]
fn two_processes_write_identical_traces() {
    let bin = env!("CARGO_BIN_EXE_roboloop");
    let base = std::env::temp_dir().join(format!("roboloop-det-{}", std::process::id()));
    let mut traces = Vec::new();
    for k in 0..2 {
        let out = base.join(format!("run{k}"));
        let status = Command::new(bin)
            .args(["run", "scenes/mr_go_to_goal.ron", "--seed", "5", "--out"])
            .arg(&out)
            .status()
            .expect("run roboloop");
        assert!(status.success());
        traces.push(std::fs::read(out.join("trace.csv")).expect("trace written"));
        let leftovers: Vec<_> = std::fs::read_dir(&out)
            .expect("out dir")
            .filter_map(|e| e.ok())
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| n.ends_with(".partial"))
            .collect();
        assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");
    }
    assert!(traces[0] == traces[1], "traces of two processes differ");
    let _ = std::fs::remove_dir_all(&base);
}

#[test]
fn snapshot_restore_mid_run_continues_identically() {
    let m = model("scenes/mr_go_to_goal.ron", None);
    let mut state = RunState::initial(&m).expect("initial state");
    let mut timers = roboloop::engine::tick::StageTimers::default();
    for _ in 0..700 {
        assert!(roboloop::engine::tick::tick(&m, &mut state, None, &mut timers).is_none());
    }
    let bytes = state.snapshot().expect("snapshot");
    let restored = RunState::restore(&bytes).expect("restore");
    let (_, straight) = roboloop::run::simulate_from(&m, state, GL, Vec::new()).expect("run on");
    let (_, resumed) = roboloop::run::simulate_from(&m, restored, GL, Vec::new()).expect("resume");
    assert!(straight.len() > 1000);
    assert!(straight == resumed, "continuation after restore differs");
}

/// Runs `scene` for `steps` physics steps with its camera(s) rendering, snapshots the
/// state, restores it into a fresh world and a fresh sensor rig, and runs on: the trace
/// from there on equals the uninterrupted run's, row for row.
fn snapshot_restore_with_cameras(scene: &str, steps: u64) {
    snapshot_restore_of(&model(scene, None), scene, steps);
}

fn snapshot_restore_of(m: &roboloop::Model, scene: &str, steps: u64) {
    let m = m.clone();
    let mut state = RunState::initial(&m).expect("initial state");
    let mut rig = roboloop::engine::rig::SensorRig::new(&m, &state, GL)
        .expect("rig")
        .expect("the scene has a camera");
    let mut timers = roboloop::engine::tick::StageTimers::default();
    for _ in 0..steps {
        let ended = roboloop::engine::tick::tick(&m, &mut state, Some(&mut rig), &mut timers);
        assert!(ended.is_none(), "{scene} ended before the snapshot");
    }
    assert!(state.step.is_multiple_of(m.trace_period));
    let restored = RunState::restore(&state.snapshot().expect("snapshot")).expect("restore");
    drop((state, rig));
    let (whole, report) = trace_of(&m);
    let (_, resumed) = roboloop::run::simulate_from(&m, restored, GL, Vec::new()).expect("resume");
    let whole = String::from_utf8(whole).expect("utf-8");
    let resumed = String::from_utf8(resumed).expect("utf-8");
    let tail: Vec<&str> = resumed.lines().skip(1).collect();
    let all: Vec<&str> = whole.lines().skip(1).collect();
    assert!(
        tail.len() > 100 && tail.len() < all.len(),
        "{scene}: {} rows",
        tail.len()
    );
    let from = all.len() - tail.len();
    for (i, (a, b)) in all[from..].iter().zip(&tail).enumerate() {
        assert!(
            a == b,
            "{scene}: row {} after the restore differs:\n{a}\n{b}",
            i
        );
    }
    assert_eq!(
        report.outcome,
        roboloop::engine::tick::Outcome::Success,
        "{scene}"
    );
}

#[test]
fn snapshot_restore_mid_run_with_the_floor_model_in_the_loop() {
    // mr_corridor: Binary-SegNet's masks drive the map, A* and DWA; 240 Hz, 10 s in.
    snapshot_restore_with_cameras("scenes/mr_corridor.ron", 2400);
}

#[test]
fn snapshot_restore_mid_run_on_visual_odometry() {
    // mr_scenario2 on its ORB visual odometry: the key-frame's features travel in the
    // snapshot; 240 Hz, 6 s in.
    let scene = "scenes/mr_scenario2.ron";
    let m = roboloop::run::prepare_with(
        Path::new(scene),
        None,
        &[roboloop::scenario::overrides::Assignment {
            path: "robots[0].controller.localization".into(),
            value: "VisualOdometry".into(),
        }],
    )
    .expect("loads");
    snapshot_restore_of(&m, scene, 1440);
}

#[test]
fn snapshot_restore_mid_run_on_the_road() {
    // uav_road: the road model, RENA and the PX4 cascade; 400 Hz, 20 s in.
    snapshot_restore_with_cameras("scenes/uav_road.ron", 8000);
}

#[test]
fn snapshot_restore_during_the_arms_scan() {
    // peg_in_hole: 1 kHz, 5 s in, in the middle of the eye-in-hand scan (about 10 s).
    snapshot_restore_with_cameras("scenes/peg_in_hole.ron", 5000);
}

/// Metrics of a robot with their bounds.
type Bounds = &'static [(&'static str, Bound)];

/// A bound on one metric of one robot.
#[derive(Clone, Copy, Debug)]
enum Bound {
    AtLeast(f64),
    AtMost(f64),
    Equals(f64),
}

/// What each shipped scenario must achieve on its own seed, besides every robot's
/// success: these metrics within these bounds. They are stated from the papers' targets
/// and the scenes' purposes (no collision, a path within 15 % of the shortest, steering
/// changes well under 0.05 rad, the quadrotor's 150 m road near 2.47 m/s, all five holes
/// with millimetre estimates), not copied from a run; re-blessing the digests never
/// changes them. `path_over_optimal` is `path_length_m / optimal_path_length_m`.
const OUTCOMES: &[(&str, &str, Bounds)] = {
    use Bound::*;
    const ROVER: &[(&str, Bound)] = &[
        ("collisions", Equals(0.0)),
        ("path_over_optimal", AtMost(1.15)),
        ("steering_angle_change_std_rad", AtMost(0.05)),
        ("min_clearance_m", AtLeast(0.05)),
    ];
    const ROVER_MODEL: &[(&str, Bound)] = &[
        ("collisions", Equals(0.0)),
        ("path_over_optimal", AtMost(1.15)),
        ("steering_angle_change_std_rad", AtMost(0.05)),
        ("min_clearance_m", AtLeast(0.05)),
        ("mask_iou", AtLeast(0.95)),
    ];
    const ROAD: &[(&str, Bound)] = &[
        ("completed", Equals(1.0)),
        ("distance_flown_m", AtLeast(150.0)),
        ("cross_track_rms_m", AtMost(0.1)),
        ("mean_speed_mps", AtLeast(2.3)),
        ("steering_angle_change_std_rad", AtMost(0.05)),
    ];
    const ARM: &[(&str, Bound)] = &[
        ("holes_inserted", Equals(5.0)),
        ("hole_estimate_error_mm_mean", AtMost(2.0)),
        ("insertion_force_peak_n", AtMost(20.0)),
    ];
    &[
        ("arm_peg_in_hole", "panda", ARM),
        ("factory", "panda", ARM),
        ("factory", "rover", ROVER_MODEL),
        (
            "factory",
            "uav",
            &[
                ("completed", Equals(1.0)),
                ("cross_track_rms_m", AtMost(0.1)),
                ("mask_iou", AtLeast(0.8)),
            ],
        ),
        ("gen_roads", "uav", ROAD),
        ("gen_rooms", "rover", ROVER),
        ("mr_clutter", "rover", ROVER),
        ("mr_corridor", "rover", ROVER_MODEL),
        (
            "mr_go_to_goal",
            "rover",
            &[
                ("collisions", Equals(0.0)),
                ("time_to_goal_secs", AtMost(10.0)),
            ],
        ),
        ("mr_hall", "rover", ROVER),
        ("mr_moving_obstacle", "rover", ROVER_MODEL),
        ("mr_scenario2", "rover", ROVER),
        (
            "peg_in_hole",
            "panda",
            &[
                ("holes_inserted", Equals(5.0)),
                ("rims_found", Equals(5.0)),
                ("refined_estimate_error_mm_max", AtMost(2.0)),
                ("registration_rmse_mm", AtMost(1.0)),
                ("insertion_force_peak_n", AtMost(20.0)),
            ],
        ),
        ("uav_road", "uav", ROAD),
        ("uav_road", "uav", &[("mask_iou", AtLeast(0.9))]),
    ]
};

/// Where `report` (of scene `stem`) falls short of [`OUTCOMES`].
fn outcome_shortfalls(stem: &str, report: &roboloop::Report) -> Vec<String> {
    let mut out = Vec::new();
    if report.outcome != roboloop::engine::tick::Outcome::Success {
        out.push(format!("{stem}: {:?}: {}", report.outcome, report.reason));
    }
    let rows: Vec<_> = OUTCOMES.iter().filter(|(s, _, _)| *s == stem).collect();
    if rows.is_empty() {
        out.push(format!("{stem}: no stated outcome (add it to OUTCOMES)"));
    }
    for (_, robot, bounds) in rows {
        let Some(r) = report.robots.get(*robot) else {
            out.push(format!("{stem}: no robot '{robot}'"));
            continue;
        };
        let metric = |k: &str| -> Option<f64> {
            if k == "path_over_optimal" {
                Some(r.metrics.get("path_length_m")? / r.metrics.get("optimal_path_length_m")?)
            } else {
                r.metrics.get(k).copied()
            }
        };
        for (key, bound) in bounds.iter() {
            let Some(v) = metric(key) else {
                out.push(format!("{stem}/{robot}: no metric {key}"));
                continue;
            };
            let ok = match bound {
                Bound::AtLeast(b) => v >= *b,
                Bound::AtMost(b) => v <= *b,
                Bound::Equals(b) => v == *b,
            };
            if !ok {
                out.push(format!("{stem}/{robot}: {key} = {v:.4}, stated {bound:?}"));
            }
        }
    }
    out
}

/// Every shipped scenario, on its own seed: the trace digest is the golden one, and the
/// run reaches its stated outcome ([`OUTCOMES`]); the outcomes are checked when blessing
/// too.
#[test]
fn shipped_scenarios_match_their_golden_digests_and_stated_outcomes() {
    let bless = std::env::var_os("ROBOLOOP_BLESS").is_some();
    let mut scenes: Vec<_> = std::fs::read_dir("scenes")
        .expect("scenes/")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "ron"))
        .collect();
    scenes.sort();
    assert!(!scenes.is_empty());
    // The scenes run on rayon's threads (both cores of a CI machine): each run is
    // deterministic on its own, and the problems are gathered in the scenes' order.
    use rayon::prelude::*;
    let per_scene: Vec<Vec<String>> = scenes
        .par_iter()
        .map(|scene| {
            let m = roboloop::prepare(scene, None).expect("shipped scenario loads");
            let (_, report) = trace_of(&m);
            let stem = scene
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
            let mut problems = outcome_shortfalls(&stem, &report);
            let golden = Path::new("tests/data/golden").join(format!("{stem}.sha256"));
            if bless {
                std::fs::write(&golden, format!("{}\n", report.trace_sha256)).expect("bless");
                return problems;
            }
            let expected = std::fs::read_to_string(&golden).unwrap_or_default();
            if expected.trim() != report.trace_sha256 {
                problems.push(format!(
                    "{}: trace digest {} != golden {:?} (re-bless if intended, see the module docs)",
                    scene.display(),
                    report.trace_sha256,
                    expected.trim()
                ));
            }
            problems
        })
        .collect();
    let mismatches: Vec<String> = per_scene.into_iter().flatten().collect();
    assert!(mismatches.is_empty(), "{}", mismatches.join("\n"));
}
