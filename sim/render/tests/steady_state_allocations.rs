//! A steady render loop allocates nothing on our side: after warm-up, the frame's buffers
//! keep their addresses, and the heap allocations per frame (counted on the rendering
//! thread) neither grow from frame to frame nor with the number of instances (for the same
//! draw calls), i.e. what is left is wgpu's fixed per-submit and per-draw bookkeeping, not
//! ours. The count is printed with
//! `--nocapture`.

// Counting needs a `GlobalAlloc`, an unsafe trait. The impl only forwards to `System`, so
// it upholds exactly the contract `System` does; this test binary is the only place the
// workspace-wide `unsafe_code = "deny"` is relaxed.
#![allow(unsafe_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use roboloop_render::{BackendChoice, BenchScene, Frame, RenderScene, Renderer};

struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.with(|c| c.set(c.get() + 1));
        // SAFETY: forwarded unchanged; the caller's guarantees for `alloc` carry over.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from `System.alloc` above with this `layout`.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.with(|c| c.set(c.get() + 1));
        // SAFETY: as for `dealloc`, and `new_size` is passed through unchanged.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations() -> u64 {
    ALLOCATIONS.with(Cell::get)
}

/// Mean allocations per frame over `frames` frames, after `frames` frames of warm-up.
fn per_frame(r: &mut Renderer, scene: &RenderScene, sample: &BenchScene, frame: &mut Frame) -> f64 {
    let camera = sample.camera(160, 120).expect("camera");
    for _ in 0..20 {
        r.render(scene, &camera, frame).expect("render");
    }
    let before = allocations();
    for _ in 0..50 {
        r.render(scene, &camera, frame).expect("render");
    }
    (allocations() - before) as f64 / 50.0
}

#[test]
fn steady_state_allocations_do_not_depend_on_the_scene() {
    let mut r = Renderer::new(BackendChoice::Gl).expect("GL adapter (Mesa llvmpipe) available");
    let sample = BenchScene::upload(&mut r).expect("upload");
    let full = sample.scene(0.0);
    // One instance per (texture, mesh) pair: the same pipelines and draw calls as the full
    // scene with fewer instances (wgpu allocates per draw call, so the draws must match).
    let mut single = full.clone();
    let key = |i: &roboloop_render::Instance| (i.material.texture.shader_code(), i.mesh);
    single.instances.sort_by_key(key);
    single.instances.dedup_by_key(|i| key(i));
    let mut frame = Frame::new();

    let many = per_frame(&mut r, &full, &sample, &mut frame);
    let pointers = (
        frame.color_rgba.as_ptr(),
        frame.depth_m.as_ptr(),
        frame.class_id.as_ptr(),
    );
    let one = per_frame(&mut r, &single, &sample, &mut frame);
    let again = per_frame(&mut r, &full, &sample, &mut frame);
    println!(
        "heap allocations per frame (wgpu internals): {} instances {many}, {} instances {one}",
        full.instances.len(),
        single.instances.len()
    );
    assert_eq!(
        pointers,
        (
            frame.color_rgba.as_ptr(),
            frame.depth_m.as_ptr(),
            frame.class_id.as_ptr()
        ),
        "frame buffers were reallocated"
    );
    assert_eq!(many, again, "allocations per frame drift between runs");
    assert!(
        (many - one).abs() < 1.0,
        "per-instance allocations: {many} with {} instances vs {one} with {}",
        full.instances.len(),
        single.instances.len()
    );

    // The scene helper refills in place too.
    let mut scene = full.clone();
    let before = allocations();
    sample.fill(1.0, &mut scene);
    assert_eq!(allocations(), before, "BenchScene::fill allocated");
}
