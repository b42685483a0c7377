//! The `roboloop` command line: one file per subcommand, each with its arguments (`Args`)
//! and its `execute`.

use std::process::ExitCode;

use clap::{Parser, Subcommand};
use roboloop::scenario::overrides::Assignment;

mod batch;
mod bench;
mod camera_study;
mod check;
mod dataset;
mod eval;
mod export;
mod generate;
mod merge;
mod plot;
mod render;
mod run;
mod train;

/// roboloop: a closed-loop robotics simulator (rapier3d physics, wgpu rendering,
/// segmentation, planners and controllers), driven by RON scenario files.
#[derive(Parser, Debug)]
#[command(version, about, long_about = None, propagate_version = true)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    Run(run::Args),
    Render(render::Args),
    Batch(batch::Args),
    Merge(merge::Args),
    Bench(bench::Args),
    Dataset(dataset::Args),
    Train(train::Args),
    Eval(eval::Args),
    Export(export::Args),
    Plot(plot::Args),
    CameraStudy(camera_study::Args),
    Check(check::Args),
    Generate(generate::Args),
}

/// Prints `value` as pretty JSON with `json`, else the table `table` makes; a failed
/// print (a closed pipe) is ignored, the work being done.
pub fn print_json_or_table(
    json: bool,
    value: &impl serde::Serialize,
    table: impl FnOnce() -> String,
) -> anyhow::Result<ExitCode> {
    use std::io::Write;
    let text = if json {
        serde_json::to_string_pretty(value)? + "\n"
    } else {
        table()
    };
    let _ = write!(std::io::stdout(), "{text}");
    Ok(ExitCode::SUCCESS)
}

/// A scenario file with its seed override and `--set` assignments.
#[derive(clap::Args, Debug)]
pub struct SceneArgs {
    /// The scenario file (RON).
    pub scene: std::path::PathBuf,
    /// Override the scenario's seed.
    #[arg(long)]
    pub seed: Option<u64>,
    #[command(flatten)]
    pub overrides: Overrides,
}

impl SceneArgs {
    /// The scenario loaded, changed by `--set`, seeded and compiled.
    pub fn prepare(&self) -> anyhow::Result<roboloop::Model> {
        Ok(roboloop::run::prepare_with(
            &self.scene,
            self.seed,
            &self.overrides.sets,
        )?)
    }
}

/// `--set PATH=VALUE`, on every command that takes a scenario.
#[derive(clap::Args, Debug)]
pub struct Overrides {
    /// Change one field of the scenario before it runs, PATH=VALUE (repeatable), e.g.
    /// robots[0].sensors.camera.tilt_down_deg=25 or
    /// 'robots[0].perception={"Model":{"path":"../assets/models/floor_irdc.safetensors"}}'.
    #[arg(long = "set", value_name = "PATH=VALUE")]
    pub sets: Vec<Assignment>,
}

impl Cli {
    /// Runs the command; an error comes back for `main` to print.
    pub fn execute(self) -> anyhow::Result<ExitCode> {
        match self.command {
            Command::Run(a) => run::execute(a),
            Command::Render(a) => render::execute(a),
            Command::Batch(a) => batch::execute(a),
            Command::Merge(a) => merge::execute(a),
            Command::Bench(a) => bench::execute(a),
            Command::Dataset(a) => dataset::execute(a),
            Command::Train(a) => train::execute(a),
            Command::Eval(a) => eval::execute(a),
            Command::Export(a) => export::execute(a),
            Command::Plot(a) => plot::execute(a),
            Command::CameraStudy(a) => camera_study::execute(a),
            Command::Check(a) => check::execute(a),
            Command::Generate(a) => generate::execute(a),
        }
    }
}

/// An error and its causes, `a: b: c`, leaving out a cause its parent's text already ends
/// with (our errors spell out their cause, `FILE: why`; `{:#}` would repeat it).
pub fn error_chain(e: &anyhow::Error) -> String {
    let mut text = e.to_string();
    for cause in e.chain().skip(1) {
        let cause = cause.to_string();
        if !text.ends_with(&cause) {
            text.push_str(": ");
            text.push_str(&cause);
        }
    }
    text
}

/// A half-open seed range `A..B`.
#[derive(Clone, Debug)]
pub struct SeedRange(pub std::ops::Range<u64>);

impl std::str::FromStr for SeedRange {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let (a, b) = s
            .split_once("..")
            .ok_or_else(|| format!("'{s}' is not A..B"))?;
        let a: u64 = a
            .trim()
            .parse()
            .map_err(|_| format!("'{a}' is not a seed"))?;
        let b: u64 = b
            .trim()
            .parse()
            .map_err(|_| format!("'{b}' is not a seed"))?;
        if b <= a {
            return Err(format!("'{s}' is empty"));
        }
        Ok(Self(a..b))
    }
}
