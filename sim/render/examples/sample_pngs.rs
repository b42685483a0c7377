//! Renders the sample scene at 320x240 and writes `render_colour.png`, `render_labels.png`
//! and `render_depth.png`: `cargo run -p roboloop-render --example sample_pngs [-- OUT_DIR
//! [WIDTH HEIGHT]]` (default `docs/img` at the workspace root, 320x240). Uses the GL backend so the pictures match the
//! tests' goldens.

use std::path::PathBuf;

use roboloop_render::{BackendChoice, BenchScene, Frame, RenderError, Renderer, png};

fn main() -> Result<(), RenderError> {
    let out = std::env::args_os()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../docs/img"));
    if let Err(e) = std::fs::create_dir_all(&out) {
        eprintln!("cannot create {}: {e}", out.display());
        std::process::exit(1);
    }
    let size: Vec<u32> = std::env::args()
        .skip(2)
        .filter_map(|a| a.parse().ok())
        .collect();
    let (width, height) = match size[..] {
        [w, h] => (w, h),
        _ => (320, 240),
    };
    let mut renderer = Renderer::new(BackendChoice::Gl)?;
    let sample = BenchScene::upload(&mut renderer)?;
    let mut frame = Frame::new();
    renderer.render(
        &sample.scene(0.0),
        &sample.camera(width, height)?,
        &mut frame,
    )?;
    png::write_color(out.join("render_colour.png"), &frame)?;
    png::write_labels(out.join("render_labels.png"), &frame)?;
    png::write_depth(out.join("render_depth.png"), &frame)?;
    println!(
        "wrote {width}x{height} colour, labels, depth to {} ({})",
        out.display(),
        renderer.adapter_info()
    );
    Ok(())
}
