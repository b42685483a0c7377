//! A person walks across the robot's lane (`scenes/mr_moving_obstacle.ron`, Binary-SegNet
//! in the loop, seed 1): the walker really crosses in front of the robot (the robot is
//! short of the crossing, close enough to have to give way, when the walker passes its
//! lane), the robot reacts (it brakes, and DWA finds the way blocked and asks A* for a new
//! plan, or turns in place towards the new plan, while the walker is in the
//! intersection), passes it closely without touching it,
//! and reaches the goal; and the grid map forgets the walker: the cells it vacated are
//! seen free again, and those that left the camera's view first fade out
//! (`obstacle_memory_secs`).

use std::path::Path;

use nalgebra::Point3;
use roboloop::Outcome;
use roboloop::engine::rig::SensorRig;
use roboloop::engine::state::RunState;
use roboloop::engine::tick::{StageTimers, tick};
use roboloop::robots::TaskStatus;
use roboloop_sim::SemanticClass;

const GL: roboloop_sim::render::BackendChoice = roboloop_sim::render::BackendChoice::Gl;

/// What the run showed.
#[derive(Debug, Default)]
struct Observed {
    /// When the walker's centre crossed the lane's centre line y = 0, seconds.
    crossed_secs: Option<f64>,
    /// How far the walker was ahead of the robot (along x) then, metres.
    walker_ahead_at_crossing_m: f64,
    /// Smallest exact distance between the robot's chassis and the walker, metres.
    min_walker_clearance_m: f64,
    /// Slowest commanded speed while the walker was within 1 m of the lane (|y| < 1), m/s.
    min_speed_near_walker_mps: f64,
    /// Control ticks at which DWA found the way blocked (and asked for a replan) or turned
    /// in place towards a new plan while the walker was within 1 m of the lane.
    blocked_near_walker: u64,
    /// Most phantom cells (see [`phantoms`]) at any control tick, in the intersection.
    peak_phantoms: usize,
    /// Phantom cells in the intersection at the end.
    phantoms_at_end: usize,
    outcome: Option<Outcome>,
    collisions: u64,
    reason: String,
}

/// Occupied map cells in the intersection (x in [-0.2, 1.0], |y| < `half_width_m`) that
/// lie more than 0.1 m from every wall and fixed obstacle and 0.4 m from the walker's
/// centre: cells that only the walker's passage can have left behind (none appear in a
/// run without the walker).
fn phantoms(state: &RunState, walker_xy: [f64; 2], half_width_m: f64) -> usize {
    let map = &state.robots[0]
        .as_rover()
        .expect("rover")
        .nav
        .as_ref()
        .expect("navigation")
        .map;
    let g = *map.geometry();
    (0..g.len())
        .map(|i| g.cell(i))
        .filter(|&c| map.is_occupied(c))
        .filter(|&c| {
            let [x, y] = g.cell_to_world(c);
            let inside = (-0.2..=1.0).contains(&x) && y.abs() < half_width_m;
            let from_walker = (x - walker_xy[0]).hypot(y - walker_xy[1]);
            inside
                && from_walker > 0.4
                && state
                    .world
                    .point_clearance(Point3::new(x, y, 0.05), |t| {
                        t.robot.is_none() && t.class != SemanticClass::Floor && t.name != "walker"
                    })
                    .is_some_and(|d| d > 0.1)
        })
        .count()
}

fn drive(scene: &str) -> Observed {
    let m = roboloop::prepare(Path::new(scene), None).expect("loads");
    let mut state = RunState::initial(&m).expect("state");
    let mut rig = SensorRig::new(&m, &state, GL)
        .expect("rig")
        .expect("camera");
    let mut timers = StageTimers::default();
    let walker_body = state
        .world
        .tags()
        .iter()
        .find(|t| t.name == "walker")
        .map(|t| t.body)
        .expect("a walker");
    let chassis = state.robots[0].as_rover().expect("rover").body.colliders[0];
    let period = m.robots[0].as_rover().expect("rover").control_period;
    let mut seen = Observed {
        min_walker_clearance_m: f64::INFINITY,
        min_speed_near_walker_mps: f64::INFINITY,
        ..Observed::default()
    };
    let mut last_walker_y = f64::NEG_INFINITY;
    let ending = loop {
        let control_tick = state.step.is_multiple_of(period);
        let ending = tick(&m, &mut state, Some(&mut rig), &mut timers);
        let walker = state
            .world
            .body_pose(walker_body)
            .expect("walker pose")
            .translation;
        let robot = state.robots[0].as_rover().expect("rover");
        if last_walker_y < 0.0 && walker.y >= 0.0 && seen.crossed_secs.is_none() {
            seen.crossed_secs = Some(state.step as f64 * m.dt_secs);
            seen.walker_ahead_at_crossing_m = walker.x - robot.ground_truth.x;
        }
        last_walker_y = walker.y;
        if let Some(d) = state.world.min_distance(chassis, |t| t.name == "walker") {
            seen.min_walker_clearance_m = seen.min_walker_clearance_m.min(d);
        }
        let nav = robot.nav.as_ref().expect("navigation");
        if walker.y.abs() < 1.0 && robot.status == TaskStatus::Running {
            let speed = robot.held_velocity.linear_mps;
            seen.min_speed_near_walker_mps = seen.min_speed_near_walker_mps.min(speed);
            // Control runs after planning in a tick, so a replan still pending after a
            // control tick with a path is DWA's "blocked".
            // The rotation shim turning in place is the other way DWA gives way.
            if control_tick && ((nav.replan && nav.path.points_m.len() >= 2) || nav.dwa.rotating) {
                seen.blocked_near_walker += 1;
            }
        }
        if control_tick {
            let now = phantoms(&state, [walker.x, walker.y], 0.65);
            seen.peak_phantoms = seen.peak_phantoms.max(now);
        }
        if let Some(ending) = ending {
            seen.phantoms_at_end = phantoms(&state, [walker.x, walker.y], 0.65);
            break ending;
        }
    };
    seen.outcome = Some(ending.outcome);
    seen.reason = ending.reason;
    seen.collisions = state.robots[0]
        .as_rover()
        .expect("rover")
        .metrics
        .collisions;
    seen
}

#[test]
fn the_robot_gives_way_to_a_person_crossing_its_lane_and_the_map_forgets_the_trail() {
    let seen = drive("scenes/mr_moving_obstacle.ron");
    eprintln!("{seen:?}");
    assert_eq!(seen.outcome, Some(Outcome::Success), "{seen:?}");
    assert_eq!(seen.collisions, 0, "{seen:?}");
    // The walker crossed the lane just in front of the robot.
    assert!(seen.crossed_secs.is_some(), "{seen:?}");
    assert!(
        (0.4..1.0).contains(&seen.walker_ahead_at_crossing_m),
        "{seen:?}"
    );
    // It passed close, and the robot reacted: it cruises at >= 0.2 m/s here without the
    // walker.
    assert!(
        seen.min_walker_clearance_m > 0.0 && seen.min_walker_clearance_m < 0.3,
        "{seen:?}"
    );
    assert!(seen.min_speed_near_walker_mps < 0.2, "{seen:?}");
    // Giving way: DWA found the way blocked (a replan or a turn in place), or it crept
    // past at under half its cruise speed.
    assert!(
        seen.blocked_near_walker >= 1 || seen.min_speed_near_walker_mps < 0.1,
        "{seen:?}"
    );
    // The map saw the walker's cells and forgot them all again: those the camera saw
    // free once more, and those it lost from view (`obstacle_memory_secs`).
    assert!(seen.peak_phantoms >= 5, "{seen:?}");
    assert_eq!(seen.phantoms_at_end, 0, "{seen:?}");
}
