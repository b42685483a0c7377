//! Planner timings on the papers' 200 x 200 grid (0.05 m cells, two boxes as in
//! Binary-SegNet Figure 13b): A* with and without the safety cost (the uniform-cost run is
//! the baseline the safety cost is compared with), the smoother, the cost-grid update
//! (distance transform and inflation) and one DWA step (231 samples, 2 s horizon).
//!
//! Run: `CARGO_TARGET_DIR=target-control cargo bench -p roboloop-control --bench planners`.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use roboloop_control::{
    AStarParams, AStarPlanner, DwaInput, DwaParams, DwaPlanner, DwaState, GridMap, InflationParams,
    PathSmoother, Pose2, VelocityCommand,
};

fn scene() -> GridMap {
    let mut map = GridMap::new([0.0, 0.0], 0.05, 200, 200).expect("valid grid");
    map.set_obstacle_rect_m([3.0, 2.0], [4.0, 6.5]);
    map.set_obstacle_rect_m([6.0, 4.0], [7.0, 9.0]);
    map
}

fn planners(c: &mut Criterion) {
    let map = scene();
    let params = InflationParams::default();
    let mut costs = map.inflate(&params);
    let (start, goal) = ([1.0, 1.0], [9.0, 9.0]);

    let mut group = c.benchmark_group("astar_200x200");
    for safety_weight in [0.0, 2.0] {
        let mut planner = AStarPlanner::new(AStarParams { safety_weight });
        group.bench_function(format!("safety_weight_{safety_weight}"), |b| {
            b.iter(|| planner.plan(black_box(&costs), start, goal))
        });
    }
    group.finish();

    let raw = AStarPlanner::default()
        .plan(&costs, start, goal)
        .expect("reachable");
    let mut smoother = PathSmoother::default();
    c.bench_function("smooth_200x200", |b| {
        b.iter(|| smoother.smooth(black_box(&costs), black_box(&raw)))
    });

    c.bench_function("cost_grid_update_200x200", |b| {
        b.iter(|| costs.update(black_box(&map), &params))
    });

    let path = smoother.smooth(&costs, &raw);
    let mut dwa = DwaPlanner::new(DwaParams::default());
    let input = DwaInput {
        pose: Pose2::new(2.2, 2.0, 0.8),
        velocity: VelocityCommand {
            linear_mps: 0.4,
            angular_radps: 0.1,
        },
        path: &path,
        costs: &costs,
    };
    c.bench_function("dwa_step", |b| {
        b.iter(|| {
            let mut state = DwaState::default();
            dwa.step(&mut state, black_box(&input))
        })
    });
}

criterion_group! {
    name = benches;
    // Short runs: the machine is shared; the ratios between entries are what matter.
    config = Criterion::default()
        .sample_size(20)
        .warm_up_time(std::time::Duration::from_millis(500))
        .measurement_time(std::time::Duration::from_secs(2));
    targets = planners
}
criterion_main!(benches);
