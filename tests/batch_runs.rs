//! `roboloop batch`: every (scenario, configuration, seed) run once, in parallel; results
//! survive a SIGKILL and a torn last line; sharded + merged equals unsharded; `--set`
//! sweeps make one summary row per configuration; a run that errors is recorded and the
//! batch goes on with a non-zero exit.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use roboloop::tools::batch::{RunRecord, Summary};

const BIN: &str = env!("CARGO_BIN_EXE_roboloop");
const SCENE: &str = "scenes/mr_go_to_goal.ron";

fn temp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("roboloop-batch-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn batch(args: &[&str], out: &Path) -> std::process::Output {
    let output = Command::new(BIN)
        .arg("batch")
        .arg(SCENE)
        .args(args)
        .args(["--backend", "gl", "--out"])
        .arg(out)
        .output()
        .expect("roboloop batch");
    if !output.status.success() {
        eprintln!(
            "roboloop batch {args:?}: {}\n{}\n{}",
            output.status,
            String::from_utf8_lossy(&output.stdout),
            String::from_utf8_lossy(&output.stderr)
        );
    }
    output
}

fn records(dir: &Path) -> Vec<RunRecord> {
    let text = std::fs::read_to_string(dir.join("runs.jsonl")).expect("runs.jsonl");
    text.lines()
        .map(|l| serde_json::from_str(l).expect("every line is a whole record"))
        .collect()
}

fn summary(dir: &Path) -> Summary {
    serde_json::from_slice(&std::fs::read(dir.join("summary.json")).expect("summary.json"))
        .expect("summary")
}

#[test]
fn a_killed_batch_resumes_without_losing_or_repeating_runs() {
    let out = temp("resume");
    let mut child = Command::new(BIN)
        .args([
            "batch",
            SCENE,
            "--seeds",
            "0..10",
            "--jobs",
            "1",
            "--backend",
            "gl",
            "--out",
        ])
        .arg(&out)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn batch");
    let deadline = Instant::now() + Duration::from_secs(120);
    loop {
        let lines = std::fs::read_to_string(out.join("runs.jsonl"))
            .map(|t| t.lines().count())
            .unwrap_or(0);
        if lines >= 2 || Instant::now() > deadline {
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    child.kill().expect("SIGKILL");
    let _ = child.wait();
    let before = records(&out);
    assert!(
        !before.is_empty() && before.len() < 10,
        "kill came too late: {} runs",
        before.len()
    );
    // A torn record, as a write cut short would leave it.
    let mut text = std::fs::read_to_string(out.join("runs.jsonl")).expect("runs");
    text.push_str("{\"scenario\":\"scenes/mr_go_to_goal.ron\",\"config\":\"\",\"seed\":9,\"scen");
    std::fs::write(out.join("runs.jsonl"), text).expect("tear");

    let resumed = batch(&["--seeds", "0..10", "--jobs", "2"], &out);
    assert!(
        resumed.status.success(),
        "{}",
        String::from_utf8_lossy(&resumed.stderr)
    );
    let stdout = String::from_utf8_lossy(&resumed.stdout);
    assert!(stdout.contains("already in"), "{stdout}");
    let after = records(&out);
    let seeds: BTreeSet<u64> = after.iter().map(|r| r.key.seed).collect();
    assert_eq!(after.len(), 10, "each run exactly once");
    assert_eq!(seeds, (0..10).collect());
    for r in &before {
        assert!(after.contains(r), "finished run lost: seed {}", r.key.seed);
    }
    let s = summary(&out);
    assert_eq!(
        (s.groups.len(), s.groups[0].runs, s.groups[0].successes),
        (1, 10, 10)
    );
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn sharded_and_merged_equals_unsharded() {
    let whole = temp("whole");
    assert!(
        batch(&["--seeds", "0..5", "--jobs", "2"], &whole)
            .status
            .success()
    );
    let (a, b, merged) = (temp("shard0"), temp("shard1"), temp("merged"));
    assert!(
        batch(&["--seeds", "0..5", "--shard", "0/2"], &a)
            .status
            .success()
    );
    assert!(
        batch(&["--seeds", "0..5", "--shard", "1/2"], &b)
            .status
            .success()
    );
    assert_eq!(records(&a).len() + records(&b).len(), 5);
    let status = Command::new(BIN)
        .args(["merge"])
        .arg(&a)
        .arg(&b)
        .arg("--out")
        .arg(&merged)
        .status()
        .expect("merge");
    assert!(status.success());
    let one = std::fs::read(whole.join("summary.json")).expect("summary");
    let two = std::fs::read(merged.join("summary.json")).expect("merged summary");
    assert!(one == two, "merged summary differs from the unsharded one");
    for d in [whole, a, b, merged] {
        let _ = std::fs::remove_dir_all(d);
    }
}

#[test]
fn a_sweep_makes_one_row_per_configuration_and_errors_are_isolated() {
    let out = temp("sweep");
    let result = batch(
        &[
            "--seeds",
            "0..2",
            "--set",
            "robots[0].controller.tuning.max_speed_mps=0.2,0.35",
            "--set",
            "robots[0].sensors.camera.fov_deg=70,190",
        ],
        &out,
    );
    // fov 190 is out of range: those runs are errors, the others go on.
    assert_eq!(
        result.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&result.stderr)
    );
    let s = summary(&out);
    assert_eq!(s.groups.len(), 4);
    let row = |speed: &str, fov: &str| {
        let label = format!(
            "robots[0].controller.tuning.max_speed_mps={speed};robots[0].sensors.camera.fov_deg={fov}"
        );
        s.groups
            .iter()
            .find(|g| g.config == label)
            .cloned()
            .expect("row")
    };
    let (slow, fast, bad) = (row("0.2", "70"), row("0.35", "70"), row("0.35", "190"));
    assert_eq!((slow.successes, fast.successes, bad.errors), (2, 2, 2));
    let t = |g: &roboloop::tools::batch::GroupSummary| g.metrics["time_to_goal_secs"].mean;
    assert!(
        t(&slow) > t(&fast) + 1.0,
        "slower cruise must take longer: {} vs {}",
        t(&slow),
        t(&fast)
    );
    let reasons: Vec<_> = records(&out)
        .into_iter()
        .filter(|r| r.key.config.contains("190"))
        .map(|r| r.reason)
        .collect();
    assert!(
        reasons
            .iter()
            .all(|r| r.contains("fov_deg") && r.contains("190 is out of range")),
        "{reasons:?}"
    );
    let _ = std::fs::remove_dir_all(&out);
}

/// A record without its wall time (which varies), for comparing batches.
fn without_wall_time(mut records: Vec<RunRecord>) -> Vec<RunRecord> {
    for r in &mut records {
        r.wall_time_secs = 0.0;
    }
    records.sort_by(|a, b| a.key.cmp(&b.key));
    records
}

#[test]
fn worker_processes_and_threads_give_the_same_records() {
    let (threads, processes) = (temp("threads"), temp("processes"));
    for (dir, workers) in [(&threads, "threads"), (&processes, "processes")] {
        let args = ["--seeds", "0..4", "--jobs", "2", "--workers", workers];
        assert!(batch(&args, dir).status.success());
    }
    let (a, b) = (
        without_wall_time(records(&threads)),
        without_wall_time(records(&processes)),
    );
    assert_eq!(a.len(), 4);
    assert!(a == b, "the records differ:\n{a:?}\n{b:?}");
    for d in [threads, processes] {
        let _ = std::fs::remove_dir_all(d);
    }
}

#[test]
fn a_worker_process_that_dies_costs_only_its_run_and_is_started_again() {
    use roboloop::tools::batch::{BatchOptions, BatchPlan, Workers, run_batch_with};
    let out = temp("dying-worker");
    let plan = BatchPlan::new(&[PathBuf::from(SCENE)], 0..3, &[]).expect("plan");
    let options = BatchOptions {
        jobs: 1,
        shard: None,
        backend: roboloop_sim::render::BackendChoice::Gl,
        record: false,
        retry_errors: false,
    };
    // A "worker" that takes its first run and is killed: every run is one worker's life.
    let command = ["sh", "-c", "read run; kill -9 $$"]
        .map(Into::into)
        .to_vec();
    let outcome =
        run_batch_with(&plan, options, &out, &Workers::Processes { command }).expect("batch");
    assert_eq!((outcome.ran, outcome.errors), (3, 3));
    for r in records(&out) {
        assert!(
            r.reason
                .starts_with("the worker process ended during this run")
                && r.reason.contains('9'),
            "{}",
            r.reason
        );
    }
    let _ = std::fs::remove_dir_all(out);
}
