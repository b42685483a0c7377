//! `roboloop dataset`: a segmentation dataset rendered from scenarios.

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use roboloop_sim::render::BackendChoice;

use super::Overrides;

/// Render a segmentation dataset: each scenario run closed loop over consecutive
/// seeds with extra domain randomisation, every k-th camera frame written as
/// DIR/images/N.png and DIR/labels/N.png (255 = the robot's positive classes), listed
/// with its split in DIR/manifest.json: 9:1 by run, and for a generated scenario by the
/// protocol's seed blocks (train, validation; --test-block for the reserved test block).
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Scenario files (RON), used in turn.
    #[arg(required = true)]
    scenes: Vec<PathBuf>,
    /// Pairs to write.
    #[arg(long, default_value_t = 1000)]
    frames: usize,
    /// Keep every this many camera frames of a run.
    #[arg(long, default_value_t = 12)]
    every: u64,
    /// Pairs per run at most.
    #[arg(long, default_value_t = 20)]
    frames_per_run: usize,
    /// No pair before this simulated time, seconds (e.g. skip a take-off).
    #[arg(long, default_value_t = 0.0)]
    start_secs: f64,
    /// First seed (runs use seed, seed+1, ...).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Floor textures to draw from, comma-separated (e.g. FloorTiles,Plain,Wood).
    #[arg(long, value_delimiter = ',')]
    floor_textures: Option<Vec<String>>,
    /// Probability of compositing a frame's foreground onto a random procedural
    /// background (peg-in-hole-segmentation.txt, Algorithm 1), 0-1.
    #[arg(long, default_value_t = 0.0)]
    composite: f64,
    /// Probability, per obstacle and wall and run, of a wide draw of its look: any
    /// albedo (half of the time one close to the floor's), and a texture from the
    /// floor set or the walls' (so colour alone cannot tell obstacle from floor), 0-1.
    #[arg(long, default_value_t = 0.0)]
    wide_colours: f64,
    /// Only the scenarios' own randomisation.
    #[arg(long)]
    no_randomize: bool,
    /// Output folder.
    #[arg(long)]
    out: PathBuf,
    /// Render backend: auto, gl, vulkan, metal, dx12.
    #[arg(long, default_value = "auto")]
    backend: BackendChoice,
    /// Generated scenarios: render the reserved test block's worlds instead of the train
    /// and validation blocks' (docs/protocol.md).
    #[arg(long)]
    test_block: bool,
    /// Drive each run with the scenario's own perception (e.g. a model set by --set)
    /// instead of the labels: the pairs are then the frames that perception meets when it
    /// drives itself (DAgger's data), still labelled by the renderer.
    #[arg(long)]
    keep_perception: bool,
    /// Keep only the runs that fail, and of each only the frames of its last SECS
    /// simulated seconds (the latest --frames-per-run of them): the frames just before a
    /// collision, the hardest of DAgger's data when --keep-perception drives on a model.
    #[arg(long, value_name = "SECS")]
    before_failure: Option<f64>,
    #[command(flatten)]
    overrides: Overrides,
}

/// Renders the dataset.
pub fn execute(args: Args) -> anyhow::Result<ExitCode> {
    let Args {
        scenes,
        frames,
        every,
        frames_per_run,
        start_secs,
        seed,
        floor_textures,
        composite,
        wide_colours,
        no_randomize,
        out,
        backend,
        test_block,
        keep_perception,
        before_failure,
        overrides,
    } = args;
    if let Some(secs) = before_failure
        && !(secs.is_finite() && secs > 0.0)
    {
        anyhow::bail!("--before-failure must be a positive number of seconds, not {secs}");
    }
    if !(0.0..=1.0).contains(&composite) {
        anyhow::bail!("--composite must be a probability in [0, 1], not {composite}");
    }
    if !(0.0..=1.0).contains(&wide_colours) {
        anyhow::bail!("--wide-colours must be a probability in [0, 1], not {wide_colours}");
    }
    if no_randomize && wide_colours > 0.0 {
        anyhow::bail!("--wide-colours is a randomisation: it cannot go with --no-randomize");
    }
    let mut options = roboloop::tools::dataset::DatasetOptions {
        frames,
        every,
        frames_per_run,
        start_secs,
        seed,
        randomize: !no_randomize,
        backend,
        composite,
        wide_colours,
        sets: roboloop::scenario::overrides::pairs(&overrides.sets),
        test_block,
        keep_perception,
        before_failure_secs: before_failure,
        ..Default::default()
    };
    if let Some(names) = floor_textures {
        options.floor_textures = names
            .iter()
            .map(|n| {
                ron::from_str::<roboloop_sim::TextureKind>(n)
                    .with_context(|| format!("--floor-textures: unknown texture '{n}'"))
            })
            .collect::<anyhow::Result<_>>()?;
    }
    let bar = indicatif::ProgressBar::new(frames as u64);
    let manifest = roboloop::tools::dataset::generate(&scenes, &options, &out, |n| {
        bar.set_position(n as u64);
    })?;
    bar.finish_and_clear();
    let val = manifest
        .frames
        .iter()
        .filter(|f| f.split != "train")
        .count();
    let _ = writeln!(
        std::io::stdout(),
        "wrote {} pairs ({} train, {val} val or test) of {}x{} to {}",
        manifest.frames.len(),
        manifest.frames.len() - val,
        manifest.width,
        manifest.height,
        out.display()
    );
    Ok(ExitCode::SUCCESS)
}
