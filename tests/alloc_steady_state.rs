//! No heap allocation per tick in steady state (issue #9): a counting global allocator
//! wraps the system one, each shipped loop runs past its warm-up (first frames, first
//! plans, buffers grown to size), and the allocations of the next ticks are counted and
//! attributed to the tick's stages ([`roboloop::engine::tick::current_stage`]).
//!
//! What is asserted (measured in the test build, which has debug assertions on):
//! - perceive (masks, segmentation, mapping, fusion), plan (A*, pruning, smoothing into
//!   reused paths), control (DWA; the arm's controller), actuate and evaluate: zero
//!   allocations, with two exceptions in the quadrotor's loop below;
//! - sense: at most what a bare `Renderer::render` allocates per frame (137 on GL), so
//!   the scene update, sensor effects and readback add nothing. Those are wgpu's own:
//!   the staging buffers of `queue.write_buffer`, command encoder and render pass
//!   bookkeeping, resource trackers, `submit`, `map_async`'s callback, and in debug
//!   builds its lock tracing;
//! - physics: at most a bound per step, above what rapier 0.36 measured here. Its step
//!   takes its lists of modified bodies and joints (`mem::take`), so the next writes
//!   allocate them anew; it builds per-island solver sync state (`StageSync::new`) every
//!   step; the arm's multibody builds its mass matrix and LU factors in fresh nalgebra
//!   matrices (`Multibody::update_mass_matrix`, 63 % of the arm's 79 per step), and with
//!   contact recycling off (peg-in-hole) every contact manifold is rebuilt
//!   (`ContactManifold::take`, 30 %); debug builds add the narrow phase's validation.
//!   Those are in rapier (not ours to change); the bounds keep them from growing
//!   unnoticed;
//! - the quadrotor: RENA (control, at the guidance rate) builds its result and working
//!   lists afresh per mask (69 per guidance step: polynomial fits, ray transitions, row
//!   medians, the boxed estimate), and setting its rotor forces (actuate) allocates
//!   rapier's modified-body list, one per step.
//!
//! Only allocations made through Rust's global allocator are seen: Mesa's llvmpipe (the
//! GL driver under wgpu) allocates through libc directly and is not counted.
//!
//! A failure names the stage. To find the call sites, count `__rust_alloc` with perf's
//! uprobes and call graphs (capturing backtraces inside the allocator can deadlock in
//! wgpu), e.g. `perf probe -x TESTBIN __rust_alloc` then `perf record -e
//! probe_TESTBIN:__rust_alloc --call-graph dwarf TESTBIN camera` and `perf report`
//! filtered on the stage's function (`--parent 'SensorRig::capture'`).

#![allow(
    unsafe_code,
    reason = "a #[global_allocator] is an unsafe impl; it forwards to System unchanged"
)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::path::Path;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use roboloop::engine::rig::SensorRig;
use roboloop::engine::state::RunState;
use roboloop::engine::tick::{Stage, StageTimers, current_stage, tick};
use roboloop_sim::render::BackendChoice;

/// Counts every allocation (alloc, alloc_zeroed, realloc) while armed.
struct Counting;

static ARMED: AtomicBool = AtomicBool::new(false);
/// Indexed like [`Stage::ALL`], then "the tick's thread outside any stage", then "another
/// thread".
static COUNTS: [AtomicU64; 9] = [const { AtomicU64::new(0) }; 9];
const OUTSIDE: usize = 7;
const OTHER_THREAD: usize = 8;
thread_local! {
    static TICK_THREAD: Cell<bool> = const { Cell::new(false) };
}

fn record() {
    if !ARMED.load(Ordering::Relaxed) {
        return;
    }
    let slot = if !TICK_THREAD.get() {
        OTHER_THREAD
    } else {
        current_stage().map_or(OUTSIDE, |s| s as usize)
    };
    COUNTS[slot].fetch_add(1, Ordering::Relaxed);
}

// SAFETY: every method forwards to `System` with the same arguments; counting touches
// only atomics and const-initialised thread-locals (no allocation, no re-entry).
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        record();
        // SAFETY: the caller's contract is passed on unchanged.
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        record();
        // SAFETY: as above.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        record();
        // SAFETY: as above.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: as above.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// One test at a time: the counters are global.
static SERIAL: Mutex<()> = Mutex::new(());

/// Counts the allocations of `f`, run on this thread, per slot.
fn counted(f: impl FnOnce()) -> [u64; 9] {
    for c in &COUNTS {
        c.store(0, Ordering::Relaxed);
    }
    TICK_THREAD.set(true);
    ARMED.store(true, Ordering::SeqCst);
    f();
    ARMED.store(false, Ordering::SeqCst);
    TICK_THREAD.set(false);
    std::array::from_fn(|i| COUNTS[i].load(Ordering::Relaxed))
}

/// Allocations counted over some ticks, per stage, with what ran in them.
#[derive(Debug)]
struct Counts {
    ticks: u64,
    /// Camera frames rendered.
    frames: u64,
    /// Quadrotor guidance steps (RENA runs).
    guidance_steps: u64,
    per_slot: [u64; 9],
}

impl Counts {
    fn stage(&self, s: Stage) -> u64 {
        self.per_slot[s as usize]
    }

    /// Asserts that `stages`, and the tick outside its stages, allocated nothing.
    fn assert_zero(&self, scene: &str, stages: &[Stage]) {
        for &stage in stages {
            assert_eq!(
                self.stage(stage),
                0,
                "{scene}: {} allocated {} times in {} ticks in steady state",
                stage.name(),
                self.stage(stage),
                self.ticks
            );
        }
        assert_eq!(
            self.per_slot[OUTSIDE], 0,
            "{scene}: the tick allocated outside its stages"
        );
    }

    /// Asserts that `stage` allocated at most `bound` times per `per` (ticks, frames...).
    fn assert_at_most(&self, scene: &str, stage: Stage, per: (u64, &str), bound: f64) {
        let rate = self.stage(stage) as f64 / per.0.max(1) as f64;
        assert!(
            rate <= bound,
            "{scene}: {} allocated {rate:.2} times per {} (bound {bound})",
            stage.name(),
            per.1
        );
    }
}

fn frames_and_guidance(state: &RunState) -> (u64, u64) {
    let frames = state
        .robots
        .iter()
        .map(|r| match (r.as_rover(), r.as_quadrotor()) {
            (Some(rover), _) => rover.metrics.camera_frames,
            (_, Some(quad)) => quad.metrics.camera_frames,
            _ => 0,
        })
        .sum();
    let guidance = state
        .robots
        .iter()
        .filter_map(|r| r.as_quadrotor())
        .map(|q| q.metrics.frames)
        .sum();
    (frames, guidance)
}

/// Runs `scene` for `warm_up_secs` of simulated time, then counts the allocations of the
/// next `count_secs`.
fn count(scene: &str, warm_up_secs: f64, count_secs: f64) -> Counts {
    let model = roboloop::prepare(Path::new(scene), None).expect("scenario loads");
    let mut state = RunState::initial(&model).expect("initial state");
    let mut rig = SensorRig::new(&model, &state, BackendChoice::Gl).expect("renderer");
    let mut timers = StageTimers::default();
    let steps = |secs: f64| (secs / model.dt_secs).round() as u64;
    for _ in 0..steps(warm_up_secs) {
        let ending = tick(&model, &mut state, rig.as_mut(), &mut timers);
        assert!(ending.is_none(), "{scene} ended during warm-up: {ending:?}");
    }
    let ticks = steps(count_secs);
    let (frames0, guidance0) = frames_and_guidance(&state);
    let mut ended = None;
    let per_slot = counted(|| {
        for _ in 0..ticks {
            ended = tick(&model, &mut state, rig.as_mut(), &mut timers);
            if ended.is_some() {
                break;
            }
        }
    });
    assert!(ended.is_none(), "{scene} ended while counting: {ended:?}");
    let (frames1, guidance1) = frames_and_guidance(&state);
    let counts = Counts {
        ticks,
        frames: frames1 - frames0,
        guidance_steps: guidance1 - guidance0,
        per_slot,
    };
    eprintln!("{scene}: {counts:?}");
    counts
}

/// Allocations per frame of a bare `Renderer::render` (the renderer's benchmark scene,
/// with readback) at `width x height` on GL, after a warm-up: what wgpu allocates per
/// frame, the floor of the sense stage.
fn bare_render_allocations(width: u32, height: u32) -> f64 {
    use roboloop_sim::render::{BenchScene, Frame, RenderScene, Renderer};
    let mut renderer = Renderer::new(BackendChoice::Gl).expect("renderer");
    let meshes = BenchScene::upload(&mut renderer).expect("meshes");
    let camera = meshes.camera(width, height).expect("camera");
    let (mut scene, mut frame) = (RenderScene::default(), Frame::new());
    let mut render = |k: u32| {
        meshes.fill(k as f32 * 0.033, &mut scene);
        renderer
            .render(&scene, &camera, &mut frame)
            .expect("renders");
    };
    for k in 0..10 {
        render(k);
    }
    let frames = 20;
    let per_slot = counted(|| (10..10 + frames).for_each(&mut render));
    let total: u64 = per_slot.iter().sum();
    let per_frame = total as f64 / f64::from(frames);
    eprintln!("bare render {width}x{height}: {per_frame} allocations per frame");
    per_frame
}

#[test]
fn camera_navigation_tick_allocates_only_in_wgpu_and_rapier() {
    let _serial = SERIAL
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    let scene = "mr_scenario2";
    let c = count("scenes/mr_scenario2.ron", 3.0, 2.0);
    assert!(c.frames >= 50, "{scene}: the camera must run: {c:?}");
    c.assert_zero(
        scene,
        &[
            Stage::Perceive,
            Stage::Plan,
            Stage::Control,
            Stage::Actuate,
            Stage::Evaluate,
        ],
    );
    // Sense renders 160x120: what wgpu allocates per frame, and not one allocation more.
    let render = bare_render_allocations(160, 120);
    c.assert_at_most(scene, Stage::Sense, (c.frames, "frame"), render);
    // rapier's step, measured 6.0 per step (see the module docs).
    c.assert_at_most(scene, Stage::Physics, (c.ticks, "step"), 8.0);
}

#[test]
fn road_following_tick_allocates_only_in_wgpu_rena_and_rapier() {
    let _serial = SERIAL
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    let scene = "uav_road";
    // Following the road from about 8 s.
    let c = count("scenes/uav_road.ron", 12.0, 2.0);
    assert!(c.frames >= 70 && c.guidance_steps >= 70, "{scene}: {c:?}");
    c.assert_zero(scene, &[Stage::Perceive, Stage::Plan, Stage::Evaluate]);
    let render = bare_render_allocations(128, 96);
    c.assert_at_most(scene, Stage::Sense, (c.frames, "frame"), render);
    // RENA builds its result (boxed, with the traced pixels and the fits' coefficients)
    // and its working lists afresh per mask: measured 69 per guidance step.
    c.assert_at_most(
        scene,
        Stage::Control,
        (c.guidance_steps, "guidance step"),
        90.0,
    );
    // Setting the rotor forces marks the body modified in rapier, whose list of modified
    // bodies the previous step took away (`mem::take`): one allocation per step.
    c.assert_at_most(scene, Stage::Actuate, (c.ticks, "step"), 1.0);
    // rapier's step, measured 2.0 per step.
    c.assert_at_most(scene, Stage::Physics, (c.ticks, "step"), 3.0);
}

#[test]
fn peg_in_hole_tick_allocates_only_in_rapier() {
    let _serial = SERIAL
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    let scene = "arm_peg_in_hole";
    let c = count("scenes/arm_peg_in_hole.ron", 2.0, 1.0);
    c.assert_zero(
        scene,
        &[
            Stage::Sense,
            Stage::Perceive,
            Stage::Plan,
            Stage::Control,
            Stage::Actuate,
            Stage::Evaluate,
        ],
    );
    // rapier's multibody step, measured 78.8 per step (see the module docs).
    c.assert_at_most(scene, Stage::Physics, (c.ticks, "step"), 100.0);
}
