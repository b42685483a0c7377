//! A sweep on a real SLURM scheduler (`tests/slurm/run.sh`): a one-node cluster started
//! from Debian's packages, `docs/slurm_sweep.sbatch` submitted as a job array, the shards
//! merged, and the merged summary compared field by field with the unsharded batch's.
//!
//! It needs root (daemons, apt-get), so it runs only with `ROBOLOOP_SLURM_TEST=1`
//! (`.ci/run` sets it); without, it says so and does nothing.

use std::process::Command;

#[test]
fn a_slurm_job_array_merged_gives_the_unsharded_summary() {
    if std::env::var("ROBOLOOP_SLURM_TEST").as_deref() != Ok("1") {
        eprintln!("skipped: set ROBOLOOP_SLURM_TEST=1 to start a SLURM cluster and run the sweep");
        return;
    }
    let out = Command::new("tests/slurm/run.sh")
        .arg(env!("CARGO_BIN_EXE_roboloop"))
        .output()
        .expect("tests/slurm/run.sh starts");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains("over 2 groups and 8 runs: identical"),
        "{stdout}"
    );
}
