//! RENA on fixed road masks at the quadrotor's camera size (128x96) and at the paper's
//! 224x224: a curving road with speckle holes, like a segmentation output. The paper's
//! baseline, the breadth-first eight-neighbourhood search over the whole road
//! (`Rena::extract_bfs`, edrsnet-uav-road-following.txt Table IV), runs in the same
//! process as the comparison.
//!
//! Run: `cargo bench -p roboloop-perception --bench rena`

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use roboloop_perception::{Mask, Rena, RenaParams, RenaResult};

/// A road about `0.35 w` wide bending right towards the top, with 2 % of its pixels
/// knocked out.
fn road_mask(w: u32, h: u32) -> Mask {
    let mut state = 0x2545_f491_u32;
    Mask::from_fn(w, h, |x, y| {
        state ^= state << 13;
        state ^= state >> 17;
        state ^= state << 5;
        let up = f64::from(h - y) / f64::from(h);
        let centre = f64::from(w) * (0.5 + 0.15 * up * up);
        let half = 0.175 * f64::from(w);
        (f64::from(x) + 0.5 - centre).abs() <= half && state % 100 >= 2
    })
}

fn bench_rena(c: &mut Criterion) {
    let mut group = c.benchmark_group("rena");
    for (w, h) in [(128, 96), (224, 224)] {
        let mask = road_mask(w, h);
        let mut rena = Rena::new(RenaParams::default());
        assert!(
            matches!(rena.extract(&mask), RenaResult::Road(_)),
            "the bench mask must hold a road"
        );
        group.bench_function(format!("extract_{w}x{h}"), |b| {
            b.iter(|| black_box(rena.extract(black_box(&mask))));
        });
        group.bench_function(format!("bfs_baseline_{w}x{h}"), |b| {
            b.iter(|| black_box(rena.extract_bfs(black_box(&mask))));
        });
    }
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .sample_size(20)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2));
    targets = bench_rena
}
criterion_main!(benches);
