//! Per-frame geometry costs at the sizes the mobile-robot scenarios use: bird's-eye
//! projection of a 160x120 floor mask onto a 200x200 grid, and closing a 160x120 mask.
//! A naive O(pixels x element) closing runs in the same process as the baseline the
//! O(pixels) implementation is compared with.
//!
//! Run: `CARGO_TARGET_DIR=target-perception cargo bench -p roboloop-perception --bench geometry`

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use roboloop_perception::{
    BevProjector, BevSpec, Homography, Intrinsics, Mask, Morphology, ObstacleMode,
    StructuringElement, analytic_ground_homography,
};

const W: u32 = 160;
const H: u32 = 120;

/// 0.5 m high camera pitched down 0.5 rad, 1.2 rad field of view.
fn ground_homography() -> Homography {
    let k = Intrinsics::from_fov(W, H, 1.2).expect("valid");
    let (s, c) = 0.5f64.sin_cos();
    let forward = Vector3::new(c, 0.0, -s);
    let right = Vector3::new(0.0, -1.0, 0.0);
    let rot = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[
        right,
        forward.cross(&right),
        forward,
    ]));
    let world_from_camera = Isometry3::from_parts(
        Translation3::new(0.0, 0.0, 0.5),
        UnitQuaternion::from_rotation_matrix(&rot),
    );
    analytic_ground_homography(&k.k_matrix(), &world_from_camera.inverse()).expect("valid")
}

/// Floor below a wavy horizon with speckle holes, like a raw segmentation.
fn floor_mask() -> Mask {
    let mut state = 12345u32;
    Mask::from_fn(W, H, |x, y| {
        state ^= state << 13;
        state ^= state >> 17;
        state ^= state << 5;
        let edge = 50.0 + 10.0 * (f64::from(x) * 0.08).sin();
        f64::from(y) > edge && state % 100 >= 3
    })
}

/// Textbook closing: every pixel visits every element offset.
fn naive_close(src: &Mask, radius: i64) -> Mask {
    let offsets: Vec<(i64, i64)> = (-radius..=radius)
        .flat_map(|dy| (-radius..=radius).map(move |dx| (dx, dy)))
        .filter(|&(dx, dy)| dx * dx + dy * dy <= radius * radius)
        .collect();
    let pass = |m: &Mask, dilate: bool| {
        Mask::from_fn(m.width, m.height, |x, y| {
            let mut hits = offsets.iter().filter_map(|&(dx, dy)| {
                let (nx, ny) = (i64::from(x) + dx, i64::from(y) + dy);
                (nx >= 0 && ny >= 0 && nx < i64::from(W) && ny < i64::from(H))
                    .then(|| m.get(nx as u32, ny as u32))
            });
            if dilate {
                hits.any(|b| b)
            } else {
                hits.all(|b| b)
            }
        })
    };
    pass(&pass(src, true), false)
}

fn bench_birdseye(c: &mut Criterion) {
    let h = ground_homography();
    let mask = floor_mask();
    let mut group = c.benchmark_group("bev_160x120_to_200x200");
    for (name, mode) in [
        ("footprint", ObstacleMode::Footprint),
        ("nearest_boundary", ObstacleMode::NearestBoundary),
    ] {
        let spec = BevSpec {
            obstacles: mode,
            ..BevSpec::default()
        };
        let mut projector = BevProjector::new(spec, W, H, &h).expect("valid");
        let mut grid = projector.new_grid();
        group.bench_function(name, |b| {
            b.iter(|| {
                projector
                    .project(black_box(&mask), &mut grid)
                    .expect("sized")
            });
        });
    }
    group.bench_function("build_lookup_once_per_camera", |b| {
        b.iter(|| BevProjector::new(BevSpec::default(), W, H, black_box(&h)).expect("valid"));
    });
    group.finish();
    // Keep the helper honest: the projection of this mask must see free cells.
    let mut projector = BevProjector::new(BevSpec::default(), W, H, &h).expect("valid");
    let mut grid = projector.new_grid();
    projector.project(&mask, &mut grid).expect("sized");
    assert!(grid.count(roboloop_perception::CellObservation::Free) > 0);
}

fn bench_closing(c: &mut Criterion) {
    let mask = floor_mask();
    let mut morph = Morphology::new();
    let mut out = Mask::default();
    let mut group = c.benchmark_group("close_160x120");
    for (name, element) in [
        ("square_r2", StructuringElement::Square { radius: 2 }),
        ("disc_r2", StructuringElement::Disc { radius: 2 }),
        ("disc_r4", StructuringElement::Disc { radius: 4 }),
        ("disc_r6", StructuringElement::Disc { radius: 6 }),
        ("disc_r8", StructuringElement::Disc { radius: 8 }),
        ("disc_r12", StructuringElement::Disc { radius: 12 }),
    ] {
        group.bench_function(name, |b| {
            b.iter(|| {
                morph
                    .close(black_box(&mask), element, &mut out)
                    .expect("sized")
            });
        });
    }
    group.bench_function("naive_disc_r2_baseline", |b| {
        b.iter(|| naive_close(black_box(&mask), 2));
    });
    group.bench_function("naive_disc_r6_baseline", |b| {
        b.iter(|| naive_close(black_box(&mask), 6));
    });
    group.finish();
    morph
        .close(&mask, StructuringElement::Disc { radius: 2 }, &mut out)
        .expect("sized");
    assert_eq!(
        out,
        naive_close(&mask, 2),
        "bench inputs disagree with the baseline"
    );
}

criterion_group!(benches, bench_birdseye, bench_closing);
criterion_main!(benches);
