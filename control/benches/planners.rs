//! Planner timings on the papers' 200 x 200 grid (0.05 m cells, two boxes as in
//! Binary-SegNet Figure 13b): A* with and without the safety cost (the uniform-cost run is
//! the baseline the safety cost is compared with), the smoother, the cost-grid update
//! (distance transform and inflation: in full, the baseline, and incremental) and one DWA
//! step (231 samples, 2 s horizon).
//!
//! Run: `CARGO_TARGET_DIR=target-control cargo bench -p roboloop-control --bench planners`.

use std::hint::black_box;

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use roboloop_control::{
    AStarParams, AStarPlanner, Cell, CostGrid, DwaInput, DwaParams, DwaPlanner, DwaState, GridMap,
    InflationParams, PathSmoother, Pose2, VelocityCommand,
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

    // The cost grid: a full update (a fresh grid, the cost of every update before updates
    // became incremental), an update after no change, and updates after one obstacle cell
    // appeared or vanished in free space, exact and with a 0.75 m distance horizon (as the
    // navigation pipeline runs it).
    let mut group = c.benchmark_group("cost_grid_200x200");
    let geometry = *map.geometry();
    group.bench_function("full", |b| {
        b.iter_batched_ref(
            || CostGrid::new(geometry),
            |grid| grid.update(black_box(&map), &params),
            BatchSize::SmallInput,
        )
    });
    group.bench_function("unchanged", |b| {
        b.iter(|| costs.update(black_box(&map), &params))
    });
    let mut flipped = map.clone();
    flipped.set_obstacle(Cell { ix: 150, iy: 40 });
    for (name, mut grid) in [
        ("one_cell_exact", CostGrid::new(geometry)),
        (
            "one_cell_horizon_0.75m",
            CostGrid::with_distance_horizon(geometry, 0.75),
        ),
    ] {
        let mut flip = false;
        group.bench_function(name, |b| {
            b.iter(|| {
                flip = !flip;
                grid.update(black_box(if flip { &flipped } else { &map }), &params)
            })
        });
    }
    group.finish();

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
