//! `roboloop render` writes frames for every robot kind with a camera: the rover's and the
//! quadrotor's at their rate, the arm's eye-in-hand camera when its scan shoots.

use std::path::Path;

use roboloop::tools::render_frames::render_frames;
use roboloop_sim::render::BackendChoice;

/// Renders `frames` frames of `scene` and checks that `robot` got each of them as three
/// PNGs (colour, labels, depth) of its camera's size; with `varied`, a colour image that is
/// not one flat colour.
fn renders(scene: &str, robot: &str, frames: u64, varied: bool) {
    let model = roboloop::prepare(Path::new(scene), None).expect("scenario loads");
    let dir = std::env::temp_dir().join(format!(
        "roboloop-render-{}-{}",
        model.scenario.name,
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&dir);
    let written = render_frames(&model, BackendChoice::Auto, frames, &dir).expect("renders");
    for k in 0..frames {
        for what in ["colour", "labels", "depth"] {
            let file = dir.join(robot).join(format!("{k:04}_{what}.png"));
            assert!(
                written.contains(&file),
                "{scene}: {} not written",
                file.display()
            );
        }
        let colour = image::open(dir.join(robot).join(format!("{k:04}_colour.png")))
            .expect("a PNG")
            .to_rgb8();
        let camera = model
            .robots
            .iter()
            .find(|r| r.name() == robot)
            .and_then(|r| r.camera())
            .expect("the robot has a camera");
        assert_eq!(
            colour.dimensions(),
            (camera.spec.width_px, camera.spec.height_px)
        );
        let first = colour.pixels().next().copied();
        assert!(
            !varied || colour.pixels().any(|p| Some(*p) != first),
            "{scene}: frame {k} of '{robot}' is one flat colour"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_rover_camera_renders() {
    renders("scenes/mr_go_to_goal.ron", "rover", 2, true);
}

#[test]
fn the_quadrotor_camera_renders() {
    // On the ground before the take-off, it looks at a hand's breadth of road.
    renders("scenes/uav_road.ron", "uav", 2, false);
}

#[test]
fn the_arm_eye_in_hand_camera_renders_when_the_scan_shoots() {
    renders("scenes/peg_in_hole.ron", "panda", 2, true);
}
