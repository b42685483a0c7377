//! `roboloop bench`: a fixed set of measurements in one process, printed as one table
//! with the machine it ran on. Timings are wall-clock measurements, never inputs to a
//! simulation, and never asserted in tests.

use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

use serde::Serialize;

use crate::engine::state::RunState;
use crate::error::Error;
use crate::run::simulate_from;
use roboloop_sim::render::{BackendChoice, BenchScene, Frame, RenderScene, Renderer};

/// Everything `roboloop bench` measured.
#[derive(Clone, Debug, Serialize)]
pub struct BenchReport {
    /// CPU model, SIMD features, threads, render adapter.
    pub machine: Machine,
    /// Renderer frames/s with readback of colour, labels and depth, per resolution.
    pub render: Vec<RenderBench>,
    /// Closed-loop runs of the shipped scenarios.
    pub scenarios: Vec<ScenarioBench>,
    /// Segmentation models: ms per frame on one thread, per kernel path.
    pub segmentation: Vec<SegmentationBench>,
}

/// One segmentation model on one kernel path.
#[derive(Clone, Debug, Serialize)]
pub struct SegmentationBench {
    /// The model file.
    pub model: String,
    /// Its architecture.
    pub arch: String,
    /// Input size.
    pub resolution: [u32; 2],
    /// `avx512`, `avx2`, `scalar`, or `graph` for the training graph (IRDC).
    pub path: String,
    /// Median wall time per frame, one thread, milliseconds.
    pub median_ms: f64,
}

/// The machine.
#[derive(Clone, Debug, Serialize)]
pub struct Machine {
    /// `model name` of /proc/cpuinfo.
    pub cpu: String,
    /// Detected SIMD features that the kernels can use.
    pub simd: Vec<String>,
    /// Threads available to the process.
    pub threads: usize,
    /// Render adapter, backend and device type.
    pub render_adapter: String,
}

/// Renderer speed at one resolution.
#[derive(Clone, Debug, Serialize)]
pub struct RenderBench {
    /// Width x height.
    pub resolution: [u32; 2],
    /// Median milliseconds per frame (render + readback of all three targets).
    pub median_ms: f64,
    /// `1000 / median_ms`.
    pub frames_per_sec: f64,
}

/// One closed-loop run.
#[derive(Clone, Debug, Serialize)]
pub struct ScenarioBench {
    /// Scenario file.
    pub scenario: String,
    /// Simulated seconds per wall second.
    pub real_time_factor: f64,
    /// Physics steps per wall second (the whole loop, not physics alone).
    pub loop_steps_per_sec: f64,
    /// Wall milliseconds per simulated second, per stage.
    pub stage_ms_per_sim_sec: Vec<(String, f64)>,
    /// Physics steps per second of wall time spent in the physics stage alone.
    pub physics_steps_per_sec: f64,
    /// Peak resident memory of the process during the run, MB (10^6 bytes): Linux's
    /// `VmHWM`, reset just before the run (`/proc/self/clear_refs`), so it is this run's
    /// peak, counting what the process already held (binary, libraries, the GL driver).
    /// `None` where the kernel does not report it.
    pub peak_rss_mb: Option<f64>,
}

/// Resets the process's peak resident set size to its current size (Linux: writing 5 to
/// `/proc/self/clear_refs`); false where that is not possible.
fn reset_peak_rss() -> bool {
    std::fs::write("/proc/self/clear_refs", "5").is_ok()
}

/// The process's peak resident set size since start or the last reset, bytes (Linux:
/// `VmHWM` of `/proc/self/status`).
pub fn peak_rss_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line
        .trim_start_matches("VmHWM:")
        .trim()
        .trim_end_matches("kB")
        .trim()
        .parse()
        .ok()?;
    Some(kb * 1024)
}

fn machine(adapter: String) -> Machine {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|s| s.trim().to_string())
        })
        .unwrap_or_else(|| std::env::consts::ARCH.to_string());
    let mut simd = Vec::new();
    #[cfg(target_arch = "x86_64")]
    {
        for (name, on) in [
            ("avx2", std::arch::is_x86_feature_detected!("avx2")),
            ("avx512f", std::arch::is_x86_feature_detected!("avx512f")),
            (
                "avx512vpopcntdq",
                std::arch::is_x86_feature_detected!("avx512vpopcntdq"),
            ),
        ] {
            if on {
                simd.push(name.to_string());
            }
        }
    }
    Machine {
        cpu,
        simd,
        threads: std::thread::available_parallelism().map_or(1, |n| n.get()),
        render_adapter: adapter,
    }
}

fn render_bench(renderer: &mut Renderer) -> Result<Vec<RenderBench>, Error> {
    let scene_meshes = BenchScene::upload(renderer)?;
    let mut scene = RenderScene::default();
    let mut frame = Frame::new();
    let mut out = Vec::new();
    for (w, h) in [(128, 96), (160, 120), (320, 240), (640, 480)] {
        let camera = scene_meshes.camera(w, h)?;
        let mut times = Vec::new();
        for k in 0..60 {
            scene_meshes.fill(k as f32 * 0.033, &mut scene);
            let start = Instant::now();
            renderer.render(&scene, &camera, &mut frame)?;
            if k >= 10 {
                times.push(start.elapsed().as_secs_f64() * 1e3);
            }
        }
        times.sort_by(f64::total_cmp);
        let median_ms = times[times.len() / 2];
        out.push(RenderBench {
            resolution: [w, h],
            median_ms,
            frames_per_sec: 1e3 / median_ms,
        });
    }
    Ok(out)
}

/// Runs the fixed set: renderer speed, then each scenario file once.
pub fn run_bench(
    scenarios: &[&Path],
    models: &[(&Path, [u32; 2])],
    backend: BackendChoice,
) -> Result<BenchReport, Error> {
    let mut renderer = Renderer::new(backend)?;
    let info = renderer.adapter_info();
    let adapter = format!("{info:?}");
    let render = render_bench(&mut renderer)?;
    drop(renderer);
    let mut runs = Vec::new();
    for path in scenarios {
        let reset = reset_peak_rss();
        let model = crate::run::prepare(path, None)?;
        let state = RunState::initial(&model)?;
        let (report, _) = simulate_from(&model, state, backend, std::io::sink())?;
        let peak_rss_mb = peak_rss_bytes().filter(|_| reset).map(|b| b as f64 / 1e6);
        let sim = report.sim_time_secs.max(1e-9);
        let physics = report
            .stage_wall_secs
            .get("physics")
            .copied()
            .unwrap_or(0.0);
        runs.push(ScenarioBench {
            scenario: path.display().to_string(),
            real_time_factor: report.real_time_factor,
            loop_steps_per_sec: report.steps as f64 / report.wall_time_secs.max(1e-9),
            stage_ms_per_sim_sec: report
                .stage_wall_secs
                .iter()
                .map(|(k, v)| (k.clone(), 1e3 * v / sim))
                .collect(),
            physics_steps_per_sec: report.steps as f64 / physics.max(1e-9),
            peak_rss_mb,
        });
    }
    let segmentation = segmentation_bench(models)?;
    Ok(BenchReport {
        machine: machine(adapter),
        render,
        scenarios: runs,
        segmentation,
    })
}

/// Times each model on a fixed pseudo-random frame, on every kernel path this CPU has,
/// in a one-thread pool.
fn segmentation_bench(models: &[(&Path, [u32; 2])]) -> Result<Vec<SegmentationBench>, Error> {
    use roboloop_perception::segnet::{Engine, KernelPath};
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .map_err(|e| Error::Unsupported(format!("thread pool: {e}")))?;
    let mut out = Vec::new();
    for (path, [w, h]) in models {
        use crate::robots::segmentation::{Network, load_shared};
        let m = load_shared(path)?;
        let err = |source| Error::Model {
            path: path.to_path_buf(),
            source,
        };
        let mut state = 0x9e37_79b9_u32;
        let rgb: Vec<u8> = (0..w * h * 3)
            .map(|_| {
                state ^= state << 13;
                state ^= state >> 17;
                state ^= state << 5;
                (state >> 24) as u8
            })
            .collect();
        let mut mask = roboloop_perception::Mask::new(*w, *h);
        let time = |f: &mut dyn FnMut() -> Result<(), Error>| -> Result<f64, Error> {
            let mut times = Vec::new();
            for k in 0..60 {
                let t = Instant::now();
                f()?;
                if k >= 10 {
                    times.push(t.elapsed().as_secs_f64() * 1e3);
                }
            }
            times.sort_by(f64::total_cmp);
            Ok(times[times.len() / 2])
        };
        let name = path.display().to_string();
        let arch = m.config.arch.name().to_string();
        match &m.network {
            Network::Folded(folded) => {
                for kp in KernelPath::ALL.into_iter().filter(|k| k.is_available()) {
                    let mut engine = Engine::new(folded, *w, *h, kp).map_err(err)?;
                    let ms = pool.install(|| {
                        time(&mut || engine.segment(&rgb, *w, *h, &mut mask).map_err(err))
                    })?;
                    out.push(SegmentationBench {
                        model: name.clone(),
                        arch: arch.clone(),
                        resolution: [*w, *h],
                        path: kp.name().into(),
                        median_ms: ms,
                    });
                }
            }
            Network::Graph(net) => {
                let mut net = net.clone();
                let ms = pool
                    .install(|| time(&mut || net.predict(&rgb, *w, *h, &mut mask).map_err(err)))?;
                out.push(SegmentationBench {
                    model: name,
                    arch,
                    resolution: [*w, *h],
                    path: "graph".into(),
                    median_ms: ms,
                });
            }
        }
    }
    Ok(out)
}

impl BenchReport {
    /// The table.
    pub fn table(&self) -> String {
        let m = &self.machine;
        let mut out = String::new();
        let _ = writeln!(
            out,
            "cpu: {} ({} threads; simd: {})",
            m.cpu,
            m.threads,
            m.simd.join(" ")
        );
        let _ = writeln!(out, "render adapter: {}", m.render_adapter);
        let _ = writeln!(out, "\nrenderer, colour + labels + depth with readback:");
        for r in &self.render {
            let _ = writeln!(
                out,
                "  {:>4}x{:<4} {:>8.3} ms/frame {:>8.0} frames/s",
                r.resolution[0], r.resolution[1], r.median_ms, r.frames_per_sec
            );
        }
        let _ = writeln!(out, "\nclosed loop (one run each):");
        for s in &self.scenarios {
            let _ = writeln!(
                out,
                "  {:<28} {:>7.1}x real time {:>9.0} steps/s",
                s.scenario, s.real_time_factor, s.loop_steps_per_sec
            );
            let stages: Vec<String> = s
                .stage_ms_per_sim_sec
                .iter()
                .map(|(k, v)| format!("{k} {v:.1}"))
                .collect();
            let _ = writeln!(out, "    ms per simulated second: {}", stages.join(", "));
            let peak = s
                .peak_rss_mb
                .map_or_else(|| "not measured".to_string(), |mb| format!("{mb:.0} MB"));
            let _ = writeln!(
                out,
                "    physics alone: {:.0} steps/s; peak resident memory {peak}",
                s.physics_steps_per_sec
            );
        }
        let _ = writeln!(out, "\nsegmentation, one thread, ms per frame:");
        for b in &self.segmentation {
            let name = Path::new(&b.model)
                .file_name()
                .map_or(b.model.clone(), |n| n.to_string_lossy().into_owned());
            let _ = writeln!(
                out,
                "  {:<36} {:<14} {:>4}x{:<4} {:<7} {:>7.3} ms",
                name, b.arch, b.resolution[0], b.resolution[1], b.path, b.median_ms
            );
        }
        out
    }
}
