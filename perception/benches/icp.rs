//! ICP on a fixed synthetic scan (peg-in-hole-segmentation.txt Section 5): the visible
//! surfaces of a 200 x 150 x 40 mm block (top and two sides, 4 mm grid, 2828 points) as
//! the target, a sparser scan of the same surfaces on a shifted 7 mm grid (893 points) as the
//! source, 15 mm and 4 degrees off. Point-to-plane and point-to-point from the same
//! guess, and the target's preparation (k-d tree and PCA normals).
//!
//! Run: `cargo bench -p roboloop-perception --bench icp`

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use roboloop_perception::{IcpMethod, IcpParams, IcpTarget, icp};

const SIZE_M: [f64; 3] = [0.2, 0.15, 0.04];

/// The top (z = 0) and the +x and +y faces of the block, sampled every `step_m` from
/// `offset_m`.
fn block_surface(step_m: f64, offset_m: f64) -> Vec<Point3<f64>> {
    let [sx, sy, sz] = SIZE_M;
    let range = |len: f64| {
        let n = ((len - offset_m) / step_m).floor() as usize + 1;
        (0..n).map(move |i| offset_m + i as f64 * step_m)
    };
    let mut points = Vec::new();
    for x in range(sx) {
        for y in range(sy) {
            points.push(Point3::new(x, y, 0.0));
        }
    }
    for z in range(sz).skip(1) {
        for y in range(sy) {
            points.push(Point3::new(sx, y, -z));
        }
        for x in range(sx) {
            points.push(Point3::new(x, sy, -z));
        }
    }
    points
}

fn bench_icp(c: &mut Criterion) {
    let viewpoint = Point3::new(0.4, 0.4, 0.5);
    let target_points = block_surface(0.004, 0.0);
    let target = IcpTarget::with_estimated_normals(target_points.clone(), 12, &viewpoint)
        .expect("target builds");
    let truth = Isometry3::from_parts(
        Translation3::new(0.012, -0.009, 0.004),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 4f64.to_radians()),
    );
    // The source in its own frame: target_from_source = truth.
    let source: Vec<Point3<f64>> = block_surface(0.007, 0.0017)
        .iter()
        .map(|p| truth.inverse() * p)
        .collect();
    let mut group = c.benchmark_group("icp");
    // Point-to-point pairs points of two different samplings, which biases it by a few
    // millimetres here; point-to-plane slides along the surfaces and lands within 1 mm.
    for (name, method, tolerance_m) in [
        ("point_to_plane", IcpMethod::PointToPlane, 1e-3),
        ("point_to_point", IcpMethod::PointToPoint, 1e-2),
    ] {
        let params = IcpParams {
            method,
            ..IcpParams::default()
        };
        let result = icp(&source, &target, &Isometry3::identity(), &params).expect("registers");
        let error =
            (result.target_from_source.translation.vector - truth.translation.vector).norm();
        assert!(error < tolerance_m, "{name}: off by {error} m");
        group.bench_function(
            format!("{name}_{}_to_{}", source.len(), target.points().len()),
            |b| {
                b.iter(|| {
                    black_box(icp(
                        black_box(&source),
                        &target,
                        &Isometry3::identity(),
                        &params,
                    ))
                });
            },
        );
    }
    group.bench_function(
        format!("target_kdtree_and_normals_{}", target_points.len()),
        |b| {
            b.iter(|| {
                black_box(IcpTarget::with_estimated_normals(
                    target_points.clone(),
                    12,
                    &viewpoint,
                ))
            });
        },
    );
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .sample_size(10)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2));
    targets = bench_icp
}
criterion_main!(benches);
