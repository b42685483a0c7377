//! Same scenario + seed -> bit-identical `trace.csv`: within one process, across two
//! processes, and after a snapshot/restore in the middle of a run. A committed golden
//! digest per shipped scenario catches unintended changes to physics or control.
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

#[test]
fn shipped_scenarios_match_their_golden_digests() {
    let bless = std::env::var_os("ROBOLOOP_BLESS").is_some();
    let mut scenes: Vec<_> = std::fs::read_dir("scenes")
        .expect("scenes/")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "ron"))
        .collect();
    scenes.sort();
    assert!(!scenes.is_empty());
    let mut mismatches = Vec::new();
    for scene in scenes {
        let m = roboloop::prepare(&scene, None).expect("shipped scenario loads");
        let (_, report) = trace_of(&m);
        let stem = scene
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        let golden = Path::new("tests/data/golden").join(format!("{stem}.sha256"));
        if bless {
            std::fs::write(&golden, format!("{}\n", report.trace_sha256)).expect("bless");
            continue;
        }
        let expected = std::fs::read_to_string(&golden).unwrap_or_default();
        if expected.trim() != report.trace_sha256 {
            mismatches.push(format!(
                "{}: trace digest {} != golden {:?} (re-bless if intended, see the module docs)",
                scene.display(),
                report.trace_sha256,
                expected.trim()
            ));
        }
    }
    assert!(mismatches.is_empty(), "{}", mismatches.join("\n"));
}
