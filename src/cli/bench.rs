//! `roboloop bench`: this machine's renderer and closed-loop speeds.

use std::path::PathBuf;
use std::process::ExitCode;

use roboloop_sim::render::BackendChoice;

/// Measure this machine: renderer frames/s at 128x96..640x480 with readback, and the
/// closed-loop real-time factor and per-stage split of each shipped scenario. Build
/// with --release for meaningful numbers.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Print JSON instead of the table.
    #[arg(long)]
    json: bool,
    /// Render backend: auto, gl, vulkan, metal, dx12.
    #[arg(long, default_value = "auto")]
    backend: BackendChoice,
}

/// Measures.
pub fn execute(args: Args) -> anyhow::Result<ExitCode> {
    let Args { json, backend } = args;
    let scenes = [
        std::path::Path::new("scenes/mr_go_to_goal.ron"),
        std::path::Path::new("scenes/mr_scenario2.ron"),
        std::path::Path::new("scenes/mr_corridor.ron"),
        std::path::Path::new("scenes/uav_road.ron"),
        std::path::Path::new("scenes/arm_peg_in_hole.ron"),
        std::path::Path::new("scenes/factory.ron"),
    ];
    let mut models: Vec<(PathBuf, [u32; 2])> = Vec::new();
    for (file, size) in [
        ("floor_binary_segnet", [160, 120]),
        ("floor_real_segnet", [160, 120]),
        ("floor_irdc", [160, 120]),
        ("road_binary_segnet", [128, 96]),
    ] {
        let p = PathBuf::from(format!("assets/models/{file}.safetensors"));
        if p.exists() {
            models.push((p, size));
        }
    }
    let models: Vec<(&std::path::Path, [u32; 2])> =
        models.iter().map(|(p, s)| (p.as_path(), *s)).collect();
    let report = roboloop::tools::bench::run_bench(&scenes, &models, backend)?;
    super::print_json_or_table(json, &report, || report.table())
}
