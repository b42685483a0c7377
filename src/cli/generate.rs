//! `roboloop generate`: the concrete scenario a generated template gives for one seed.

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

use roboloop::scenario::generate::{self, Split};

use super::SceneArgs;

/// Write the concrete scenario that a template with a `generator` gives for one seed (the
/// world, lights and robot placements filled in), as RON, to stdout or --out. The file
/// runs as it stands; its block (train, validation, test) is noted in its description.
#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(flatten)]
    scene: SceneArgs,
    /// Write here instead of stdout; relative asset paths stay relative to the
    /// template's folder, so write next to it.
    #[arg(long)]
    out: Option<PathBuf>,
}

/// Writes it.
pub fn execute(args: Args) -> anyhow::Result<ExitCode> {
    let mut template = roboloop::run::load_with(&args.scene.scene, &args.scene.overrides.sets)?;
    if template.generator.is_none() {
        anyhow::bail!(
            "{}: the scenario has no generator (it is concrete already)",
            args.scene.scene.display()
        );
    }
    if let Some(seed) = args.scene.seed {
        template.seed = seed;
    }
    let mut scenario = generate::expand(&template, &args.scene.scene)?;
    let split = Split::of(scenario.seed);
    scenario.description = format!(
        "{} (generated from {}, seed {}, {} block)",
        scenario.description,
        args.scene.scene.display(),
        scenario.seed,
        split.name()
    );
    let text = generate::to_ron(&scenario)? + "\n";
    match &args.out {
        Some(path) => roboloop::outputs::report::write_atomic(path, text.as_bytes())?,
        None => {
            let _ = write!(std::io::stdout(), "{text}");
        }
    }
    Ok(ExitCode::SUCCESS)
}
