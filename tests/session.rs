//! The library's step-by-step face (`roboloop::session::Session`) and the scenario's
//! `External` controller and perception:
//!
//! - a session on a scenario without external parts gives the run `roboloop run` gives,
//!   bit for bit;
//! - a proportional controller of the caller's drives `mr_go_to_goal` to its goal;
//! - masks handed in from outside that equal the labels give the run the labels give
//!   (the same trace, bit for bit);
//! - a command-line run of an external scenario ends with a named reason, and bad
//!   commands and masks are refused with one.

use std::path::Path;

use roboloop::Outcome;
use roboloop::robots::Command;
use roboloop::scenario::overrides::Assignment;
use roboloop::session::{Input, Session};

fn set(path: &str, value: &str) -> Assignment {
    Assignment {
        path: path.into(),
        value: value.into(),
    }
}

/// Drives a session to its end: the labels as masks, `command` for commands.
fn drive(session: &mut Session, mut command: impl FnMut(&Session, usize) -> Command) {
    while let Some(input) = session.advance() {
        match input {
            Input::Mask { robot } => {
                let mask = session
                    .camera_output(robot)
                    .expect("a robot asking for a mask has a camera")
                    .frame
                    .class_id
                    .iter()
                    .map(|&c| u8::from(c == roboloop_sim::SemanticClass::Floor.id()))
                    .collect::<Vec<_>>();
                session.set_mask(robot, &mask).expect("mask accepted");
            }
            Input::Command { robot } => {
                let c = command(session, robot);
                session.set_command(robot, &c).expect("command accepted");
            }
        }
    }
}

#[test]
fn a_session_without_external_parts_is_the_command_line_run() {
    let path = Path::new("scenes/mr_go_to_goal.ron");
    let sets = [set("duration_secs", "4.0")];
    let model = roboloop::run::prepare_with(path, Some(5), &sets).expect("loads");
    let (report, _) = roboloop::simulate(&model, std::io::sink()).expect("runs");
    let mut session = Session::open(path, Some(5), &sets).expect("opens");
    drive(&mut session, |_, _| unreachable!("no external controller"));
    let r = session.report().expect("ended");
    assert_eq!(r.trace_sha256, report.trace_sha256);
    assert_eq!(r.outcome, report.outcome);
    assert_eq!(r.metrics, report.metrics);
}

#[test]
fn a_callers_controller_drives_the_rover_to_its_goal() {
    let path = Path::new("scenes/mr_go_to_goal.ron");
    // Straight for the goal past the obstacles' side: the caller's waypoints, its gains.
    let sets = [
        set("robots[0].controller", r#"{"External": {"rate_hz": 30.0}}"#),
        set("robots[0].task.fail_on_collision", "true"),
    ];
    let mut session = Session::open(path, Some(2), &sets).expect("opens");
    let route = [[-0.5, -0.12], [0.0, -0.35], [0.5, -0.15], [1.2, 0.1]];
    let mut next = 0;
    let mut commands = 0;
    drive(&mut session, |s, robot| {
        commands += 1;
        let p = s.state().robots[robot]
            .as_rover()
            .expect("a rover")
            .ground_truth;
        while next + 1 < route.len() && (route[next][0] - p.x).hypot(route[next][1] - p.y) < 0.08 {
            next += 1;
        }
        let [gx, gy] = route[next];
        let heading = (gy - p.y).atan2(gx - p.x);
        let e = (heading - p.yaw + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
            - std::f64::consts::PI;
        Command::Velocity {
            linear_mps: 0.3 * e.cos().max(0.0),
            angular_radps: (2.5 * e).clamp(-2.0, 2.0),
        }
    });
    let r = session.report().expect("ended");
    assert_eq!(r.outcome, Outcome::Success, "{}", r.reason);
    // 30 Hz for the run's length: the session asked at every control instant.
    let t = r.metrics["time_to_goal_secs"];
    assert!(
        (commands as f64 - 30.0 * t).abs() <= 2.0,
        "{commands} commands in {t} s"
    );
}

#[test]
fn masks_from_outside_equal_to_the_labels_give_the_labels_run() {
    let path = Path::new("scenes/mr_scenario2.ron");
    let sets = [set("duration_secs", "6.0")];
    let model = roboloop::run::prepare_with(path, Some(3), &sets).expect("loads");
    let (labels, _) = roboloop::simulate(&model, std::io::sink()).expect("runs");
    let mut external = sets.to_vec();
    external.push(set("robots[0].perception", "External"));
    let mut session = Session::open(path, Some(3), &external).expect("opens");
    drive(&mut session, |_, _| unreachable!("no external controller"));
    let r = session.report().expect("ended");
    assert_eq!(r.trace_sha256, labels.trace_sha256, "{}", r.reason);
    // The caller's masks are scored against the labels: equal, so IoU 1.
    assert_eq!(r.metrics["mask_iou"], 1.0);
    assert!(r.metrics["camera_frames"] > 100.0);
}

#[test]
fn external_parts_on_the_command_line_end_with_a_named_reason() {
    let path = Path::new("scenes/mr_go_to_goal.ron");
    for (field, value, expected) in [
        (
            "robots[0].controller",
            r#"{"External": {"rate_hz": 30.0}}"#,
            "no command was given for t=0.000 s",
        ),
        (
            "robots[0].perception",
            "External",
            "no mask was given for its frame",
        ),
    ] {
        let model =
            roboloop::run::prepare_with(path, Some(1), &[set(field, value)]).expect("loads");
        let (report, _) = roboloop::simulate(&model, std::io::sink()).expect("runs");
        assert_eq!(report.outcome, Outcome::Error, "{field}");
        assert!(
            report.reason.contains(expected),
            "{field}: {}",
            report.reason
        );
    }
}

#[test]
fn bad_commands_and_masks_are_refused_with_a_reason() {
    let path = Path::new("scenes/mr_go_to_goal.ron");
    let sets = [
        set("robots[0].controller", r#"{"External": {"rate_hz": 30.0}}"#),
        set("robots[0].perception", "External"),
    ];
    let mut s = Session::open(path, Some(1), &sets).expect("opens");
    assert_eq!(s.advance(), Some(Input::Mask { robot: 0 }));
    let err = s
        .set_mask(0, &[1, 0, 1])
        .expect_err("wrong size")
        .to_string();
    assert!(err.contains("160 x 120 = 19200 pixels"), "{err}");
    s.set_mask(0, &vec![1; 160 * 120]).expect("a full mask");
    assert_eq!(s.advance(), Some(Input::Command { robot: 0 }));
    let nan = Command::Velocity {
        linear_mps: f64::NAN,
        angular_radps: 0.0,
    };
    let err = s.set_command(0, &nan).expect_err("NaN").to_string();
    assert!(err.contains("not finite"), "{err}");
    let quad = Command::QuadVelocity {
        velocity_mps: [0.0; 3],
        yaw_rate_radps: 0.0,
    };
    let err = s.set_command(0, &quad).expect_err("wrong kind").to_string();
    assert!(err.contains("takes Velocity or Wheels"), "{err}");
    let err = s.set_command(3, &nan).expect_err("no robot 3").to_string();
    assert!(err.contains("out of range"), "{err}");
    // Still waiting for its command, and the run goes on once it has one.
    assert_eq!(s.advance(), Some(Input::Command { robot: 0 }));
    let stop = Command::Wheels {
        left_radps: 0.0,
        right_radps: 0.0,
    };
    s.set_command(0, &stop).expect("accepted");
    assert_eq!(s.advance(), Some(Input::Mask { robot: 0 }));
    assert!(s.time_secs() > 0.0);
}
