//! `roboloop check`: validate scenario files without running them.
//!
//! `check` does everything `run` does before its first step: it parses and validates the
//! file, compiles it (a generated world drawn from its seed, the meshes and model files it
//! names read and checked) and builds the initial world. A file `check` accepts is one
//! `run` starts on.

use std::path::PathBuf;
use std::process::ExitCode;

use super::Overrides;

/// Validate scenario files without running them; prints one line per problem. Exit status
/// 2 when any file has a problem.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Scenario files (RON).
    #[arg(required = true)]
    files: Vec<PathBuf>,
    #[command(flatten)]
    overrides: Overrides,
}

/// Checks them.
pub fn execute(args: Args) -> anyhow::Result<ExitCode> {
    let mut bad = 0;
    for file in &args.files {
        match roboloop::run::preflight(file, None, &args.overrides.sets) {
            Ok(m) => println!(
                "{}: ok ({}, {} robot(s))",
                file.display(),
                m.scenario.name,
                m.robots.len()
            ),
            Err(e) => {
                bad += 1;
                eprintln!("{e}");
            }
        }
    }
    Ok(if bad == 0 {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(2)
    })
}
