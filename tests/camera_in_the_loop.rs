//! Cameras render in the tick: at their own rate, from the robot's mount, with the
//! scenario's sensor effects, deterministically; and `roboloop render` writes the PNGs.

use std::path::Path;
use std::process::Command;

use roboloop::engine::rig::SensorRig;
use roboloop::engine::state::RunState;
use roboloop::engine::tick::{StageTimers, tick};
use roboloop_sim::SemanticClass;
use roboloop_sim::render::BackendChoice;

fn model(src_edit: impl Fn(String) -> String) -> roboloop::Model {
    let path = Path::new("scenes/mr_go_to_goal.ron");
    let src = src_edit(std::fs::read_to_string(path).expect("scene"));
    let scenario = roboloop::scenario::parse_str(&src, path).expect("valid");
    roboloop::engine::model::compile(scenario, path).expect("compiles")
}

/// Runs `steps` ticks with a GL rig; returns the state and the rig.
fn run(m: &roboloop::Model, steps: u64) -> (RunState, SensorRig) {
    let mut state = RunState::initial(m).expect("state");
    let mut rig = SensorRig::new(m, &state, BackendChoice::Gl)
        .expect("renderer")
        .expect("the scene has a camera");
    let mut timers = StageTimers::default();
    for _ in 0..steps {
        assert!(tick(m, &mut state, Some(&mut rig), &mut timers).is_none());
    }
    (state, rig)
}

#[test]
fn the_camera_renders_at_its_rate_from_its_mount() {
    let m = model(|s| s);
    // 241 steps at 240 Hz: the camera (30 Hz, period 8) fires at steps 0, 8, ..., 240.
    let (state, rig) = run(&m, 241);
    assert_eq!(
        state.robots[0]
            .as_rover()
            .expect("rover")
            .metrics
            .camera_frames,
        31
    );
    let out = rig.camera_output(0).expect("camera output");
    let f = &out.frame;
    assert_eq!((f.width, f.height), (160, 120));
    assert_eq!(f.class_id.len(), 160 * 120);
    // The frame was taken at step 240, before that step's physics: the pose it carries is
    // the chassis pose then, times the mount. Its optical axis points forward and down.
    let forward = f.world_from_camera.rotation * nalgebra::Vector3::z();
    assert!(forward.z < -0.3 && forward.x > 0.8, "{forward:?}");
    // Floor fills the lower part of the image; an obstacle is in view.
    let floor = out.floor.count_positive() as f64 / (160.0 * 120.0);
    assert!(floor > 0.4 && floor < 0.98, "floor fraction {floor}");
    let bottom_row = &f.class_id[(119 * 160)..];
    assert!(bottom_row.iter().all(|c| *c == SemanticClass::Floor.id()));
    assert!(
        f.class_id
            .iter()
            .any(|c| *c == SemanticClass::Obstacle.id() || *c == SemanticClass::Wall.id())
    );
}

#[test]
fn noisy_frames_repeat_for_a_seed_and_change_with_it() {
    let noisy = |seed: u64| {
        model(move |s| {
            s.replace("seed: 1,", &format!("seed: {seed},")).replace(
                "rate_hz: 30.0),",
                "rate_hz: 30.0, noise_std: 0.02, blur_sigma_px: 0.8),",
            )
        })
    };
    let colour = |m: &roboloop::Model| {
        let (_, rig) = run(m, 17);
        rig.camera_output(0)
            .map(|o| o.frame.color_rgba.clone())
            .unwrap_or_default()
    };
    let a = colour(&noisy(4));
    assert_eq!(a, colour(&noisy(4)), "same seed, same noise");
    assert_ne!(a, colour(&noisy(5)), "the noise stream follows the seed");
    let clean = colour(&model(|s| s));
    assert_ne!(a, clean, "noise and blur must change the image");
}

#[test]
fn roboloop_render_writes_colour_label_and_depth_pngs() {
    let out = std::env::temp_dir().join(format!("roboloop-render-{}", std::process::id()));
    let status = Command::new(env!("CARGO_BIN_EXE_roboloop"))
        .args([
            "render",
            "scenes/mr_go_to_goal.ron",
            "--frames",
            "2",
            "--backend",
            "gl",
            "--out",
        ])
        .arg(&out)
        .status()
        .expect("roboloop render");
    assert!(status.success());
    for k in ["0000", "0001"] {
        for kind in ["colour", "labels", "depth"] {
            let path = out.join("rover").join(format!("{k}_{kind}.png"));
            let bytes = std::fs::read(&path).unwrap_or_default();
            assert!(
                bytes.starts_with(b"\x89PNG"),
                "{} missing or not a PNG",
                path.display()
            );
        }
    }
    let _ = std::fs::remove_dir_all(&out);
}
