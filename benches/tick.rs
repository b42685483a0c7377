//! A whole tick (sense -> perceive -> plan -> control -> actuate -> physics -> evaluate)
//! of every shipped scenario (`scenes/*.ron`) in steady state, the renderer on the GL
//! backend (llvmpipe where there is no GPU). The mean over many consecutive ticks, so
//! camera, planner and controller ticks weigh in at their rates; the real-time factor is
//! `dt / time per tick`. Runs end and restart (untimed) as they would in a batch.
//!
//! Run: `cargo bench -p roboloop --bench tick` (add a scene name to run one, e.g.
//! `-- tick/factory`).

#[allow(dead_code, reason = "each bench uses a part of the shared loop")]
mod support;

use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};

fn bench_ticks(c: &mut Criterion) {
    let mut group = c.benchmark_group("tick");
    for path in support::shipped_scenes() {
        let name = support::scene_name(&path);
        let mut lp = None;
        group.bench_function(name, |b| {
            let lp = lp.get_or_insert_with(|| support::Loop::new(&path));
            b.iter_custom(|iters| lp.ticks(iters));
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
    targets = bench_ticks
}
criterion_main!(benches);
