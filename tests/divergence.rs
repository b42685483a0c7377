//! Non-finite state ends a run with a named reason, never a panic: a NaN velocity put into
//! the chassis mid-run is reported as `diverged: body 'rover/chassis' ...` with the time.

use std::path::Path;

use roboloop::Outcome;
use roboloop::engine::state::RunState;

const GL: roboloop_sim::render::BackendChoice = roboloop_sim::render::BackendChoice::Gl;

#[test]
fn nan_velocity_ends_the_run_with_a_named_reason() {
    let m = roboloop::prepare(Path::new("scenes/mr_go_to_goal.ron"), None).expect("loads");
    let mut state = RunState::initial(&m).expect("state");
    let mut timers = roboloop::engine::tick::StageTimers::default();
    for _ in 0..240 {
        assert!(roboloop::engine::tick::tick(&m, &mut state, None, &mut timers).is_none());
    }
    let chassis = state.robots[0].as_rover().expect("rover").body.chassis;
    if let Some(body) = state.world.physics.bodies.get_mut(chassis) {
        body.set_linvel(rapier3d::math::Vector::new(f32::NAN, 0.0, 0.0), true);
    }
    let (report, _) =
        roboloop::run::simulate_from(&m, state, GL, Vec::new()).expect("no I/O error");
    assert_eq!(report.outcome, Outcome::Error);
    assert!(
        report.reason.starts_with("diverged: body 'rover/chassis'")
            && report.reason.ends_with("at t=1.004 s"),
        "{}",
        report.reason
    );
}
