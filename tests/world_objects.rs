//! The world a scenario describes is the world that gets built: mesh obstacles load from
//! OBJ files (as convex hulls and as triangle meshes) and stop the robot; patrolling
//! obstacles move as their motion says.

use std::path::Path;

use roboloop::Outcome;
use roboloop::engine::state::RunState;

const MINIMAL: &str = include_str!("data/scenarios/minimal.ron");
const SCENE: &str = "tests/data/scenarios/minimal.ron";

fn model_from(src: &str) -> roboloop::Model {
    let scenario = roboloop::scenario::parse_str(src, Path::new(SCENE)).expect("valid");
    roboloop::engine::model::compile(scenario, Path::new(SCENE)).expect("compiles")
}

#[test]
fn mesh_obstacles_block_the_robot() {
    for convex in [true, false] {
        // A 0.3 m cube mesh straight ahead, between the robot and its goal.
        let src = MINIMAL
            .replace(
                "shape: Box(half_extents_m: (0.1, 0.1, 0.1))",
                &format!("shape: Mesh(path: \"../meshes/cube.obj\", scale: 0.3, convex: {convex})"),
            )
            .replace(
                "position_m: (0.0, 1.0, 0.1)",
                "position_m: (0.5, 0.0, 0.15)",
            )
            .replace("task: (goal:", "task: (fail_on_collision: true, goal:");
        let m = model_from(&src);
        let mesh = m.objects[0].mesh.as_ref().expect("mesh loaded");
        assert_eq!((mesh.vertices.len(), mesh.indices.len()), (8, 12));
        let (report, _) = roboloop::simulate(&m, std::io::sink()).expect("runs");
        assert_eq!(
            report.outcome,
            Outcome::Failure,
            "convex={convex}: {}",
            report.reason
        );
        assert!(
            report.reason.contains("collided with 'crate'"),
            "{}",
            report.reason
        );
    }
}

#[test]
fn patrolling_obstacles_move_out_and_back() {
    let src = MINIMAL.replace(
        "position_m: (0.0, 1.0, 0.1),",
        "position_m: (0.0, 1.0, 0.1), motion: Patrol(to_m: (1.0, 1.0, 0.1), speed_mps: 0.5),",
    );
    let m = model_from(&src);
    let mut state = RunState::initial(&m).expect("state");
    let mut timers = roboloop::engine::tick::StageTimers::default();
    let crate_body = state
        .world
        .tags()
        .iter()
        .find(|t| t.name == "crate")
        .map(|t| t.body);
    let crate_body = crate_body.expect("crate tagged");
    let mut xs = Vec::new();
    for step in 1..=240 * 4 {
        roboloop::engine::tick::tick(&m, &mut state, None, &mut timers);
        if step % 240 == 0 {
            xs.push(
                state
                    .world
                    .body_pose(crate_body)
                    .expect("pose")
                    .translation
                    .x,
            );
        }
    }
    // 0.5 m/s over a 1 m segment: x = 0.5, 1.0, 0.5, 0.0 at t = 1, 2, 3, 4 s.
    let expected = [0.5, 1.0, 0.5, 0.0];
    for (x, e) in xs.iter().zip(expected) {
        assert!((x - e).abs() < 1e-3, "{xs:?}");
    }
}
