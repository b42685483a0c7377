//! The `roboloop` command line (the subcommands are in `cli/`).

use std::process::ExitCode;

use clap::Parser;

mod cli;

use cli::Cli;

/// Mesa's llvmpipe rasterizes on worker threads by default (one per core). At this
/// simulator's camera sizes (160x120 at 30 Hz) the hand-off to them and back costs more than
/// they save, and a batch job is meant to use one core: `mr_scenario2` with the floor model
/// ran at 15.1x real time with the workers and 16.6x without, `uav_road` at 15.4x and 20.6x
/// (this 2-core machine, same traces bit for bit). So, unless the user set it, llvmpipe
/// draws on the calling thread. GPU drivers ignore the variable.
#[allow(unsafe_code)]
fn rasterize_on_the_calling_thread() {
    if std::env::var_os("LP_NUM_THREADS").is_none() {
        // SAFETY: called first thing in `main`, before any thread exists that could read
        // or write the environment concurrently.
        unsafe { std::env::set_var("LP_NUM_THREADS", "0") };
    }
}

fn main() -> ExitCode {
    rasterize_on_the_calling_thread();
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| {
                tracing_subscriber::EnvFilter::new("warn,wgpu_hal::gles::egl=off")
            }),
        )
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    match cli.execute() {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {}", cli::error_chain(&e));
            ExitCode::from(2)
        }
    }
}
