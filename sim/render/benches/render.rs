//! Frames per second of `Renderer::render` with readback of all three targets (colour,
//! labels, depth) for the sample scene (50 boxes, textured floor, walls, road, robot) at
//! four resolutions. Criterion's "thrpt" column is frames/s.
//!
//! `cargo bench -p roboloop-render` uses `BackendChoice::Auto`: set `WGPU_BACKEND=gl` or
//! `vulkan` to pick one. The adapter is printed first, for the table.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use roboloop_render::{BackendChoice, BenchScene, Frame, Renderer};

fn render(c: &mut Criterion) {
    let mut renderer = match Renderer::new(BackendChoice::Auto) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("skipping render bench: {e}");
            return;
        }
    };
    eprintln!("adapter: {}", renderer.adapter_info());
    let sample = match BenchScene::upload(&mut renderer) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("skipping render bench: {e}");
            return;
        }
    };
    let mut scene = sample.scene(0.0);
    let mut frame = Frame::new();
    let mut group = c.benchmark_group("render_readback");
    group.throughput(Throughput::Elements(1));
    for (w, h) in [(128, 96), (160, 120), (320, 240), (640, 480)] {
        let Ok(camera) = sample.camera(w, h) else {
            continue;
        };
        let mut t = 0.0f32;
        group.bench_function(format!("{w}x{h}"), |b| {
            b.iter(|| {
                t += 1.0 / 30.0;
                sample.fill(t, &mut scene);
                if let Err(e) = renderer.render(&scene, &camera, &mut frame) {
                    panic!("render failed: {e}");
                }
            })
        });
    }
    group.finish();
}

criterion_group!(benches, render);
criterion_main!(benches);
