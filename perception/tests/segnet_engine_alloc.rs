//! The engine allocates nothing per Binary-SegNet frame: a counting global allocator sees
//! zero allocations across ten `Engine::segment` calls after the first. (The real-valued
//! twin's gemm-backed layers do allocate: gemm 0.19 packs into a fresh buffer per product.)
// A global allocator must implement the `unsafe` trait `GlobalAlloc`. Invariant: every
// method forwards to `System` with the caller's own arguments unchanged, so System's
// contract is the caller's contract; the counter is a plain atomic.
#![allow(unsafe_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use roboloop_perception::Mask;
use roboloop_perception::segnet::{
    Engine, FoldedNet, KernelPath, Model, ModelConfig, synthetic_floor_scene,
};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: see the file comment; pure forwarding to `System`.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: forwarded unchanged.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded unchanged.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: forwarded unchanged.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn no_allocation_per_frame_in_steady_state() {
    for config in [
        ModelConfig::binary_segnet(8),
        ModelConfig::binary_segnet(16),
    ] {
        let model = Model::new(config, 2).expect("valid");
        let net = FoldedNet::from_model(&model).expect("segnet");
        let frame = synthetic_floor_scene(160, 120, &mut ChaCha8Rng::seed_from_u64(3));
        let mut engine = Engine::new(&net, 160, 120, KernelPath::detect()).expect("engine");
        let mut mask = Mask::new(160, 120);
        engine
            .segment(&frame.rgb, 160, 120, &mut mask)
            .expect("warm-up");
        let before = ALLOCATIONS.load(Ordering::Relaxed);
        for _ in 0..10 {
            engine
                .segment(&frame.rgb, 160, 120, &mut mask)
                .expect("segments");
        }
        let after = ALLOCATIONS.load(Ordering::Relaxed);
        assert_eq!(
            after - before,
            0,
            "{config:?}: allocations during 10 frames"
        );
    }
}
