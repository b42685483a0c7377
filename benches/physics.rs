//! The rapier step inside whole scenario worlds, in the closed loop: `factory.ron` (the
//! rover, the quadrotor and the arm in one world at 1 kHz) and the single-robot scenes
//! (the rover among its obstacles, the quadrotor over its road, the arm at its plate).
//! Each tick runs whole (so the robots move as they do in a run: rolling, flying,
//! pressing the peg); only its physics stage is timed. Robots alone on a bare floor are in
//! `sim/benches/physics.rs`.
//!
//! Run: `cargo bench -p roboloop --bench physics`

#[allow(dead_code, reason = "each bench uses a part of the shared loop")]
mod support;

use std::path::Path;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};

fn bench_physics(c: &mut Criterion) {
    let mut group = c.benchmark_group("physics_step");
    for scene in [
        "scenes/mr_go_to_goal.ron",
        "scenes/uav_road.ron",
        "scenes/arm_peg_in_hole.ron",
        "scenes/factory.ron",
    ] {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(scene);
        let mut lp = None;
        group.bench_function(support::scene_name(&path), |b| {
            let lp = lp.get_or_insert_with(|| support::Loop::new(&path));
            b.iter_custom(|iters| lp.physics(iters));
        });
    }
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .sample_size(10)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2));
    targets = bench_physics
}
criterion_main!(benches);
