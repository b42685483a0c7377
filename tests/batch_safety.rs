//! The safety of a batch folder: a corrupt line of `runs.jsonl` is named (FILE:LINE) and
//! moved into `runs.corrupt.jsonl`, the valid records around it kept and not run again;
//! `merge` and `plot` refuse corrupt lines unless `--skip-corrupt`; one batch per folder
//! (the second names the holder's pid); a SIGKILLed batch resumes with each seed run
//! exactly once; `--retry-errors` runs `error` records again and supersedes them.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use roboloop::Outcome;
use roboloop::tools::batch::results::{CORRUPT_FILE, RUNS_FILE, read_runs};
use roboloop::tools::batch::{FolderLock, ResultsFile, RunKey, RunRecord, Summary};

const BIN: &str = env!("CARGO_BIN_EXE_roboloop");
const SCENE: &str = "scenes/mr_go_to_goal.ron";
/// Short runs: the robot does not reach the goal (outcome failure), which is all these
/// tests need.
const SHORT: &str = "duration_secs=2";
const GARBAGE: &str = "{\"scenario\":\"scenes/mr_go_to_goal.ron\",\"seed\":XX garbage";

fn temp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("roboloop-safety-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

fn record(seed: u64, outcome: Outcome) -> RunRecord {
    RunRecord {
        key: RunKey {
            scenario: "scenes/x.ron".into(),
            config: String::new(),
            seed,
        },
        scenario_name: "x".into(),
        outcome,
        reason: format!("seed {seed}"),
        metrics: BTreeMap::from([("m".to_string(), seed as f64)]),
        sim_time_secs: 1.0,
        wall_time_secs: 0.5,
        trace_sha256: format!("{seed:064x}"),
    }
}

fn line(r: &RunRecord) -> String {
    serde_json::to_string(r).expect("json") + "\n"
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_default()
}

fn text(output: &Output) -> String {
    format!(
        "{}\n{}\n{}",
        output.status,
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    )
}

fn batch_command(seeds: &str, out: &Path, extra: &[&str]) -> Command {
    let mut c = Command::new(BIN);
    c.args(["batch", SCENE, "--seeds", seeds, "--set", SHORT])
        .args(["--backend", "gl", "--out"])
        .arg(out)
        .args(extra);
    c
}

fn batch(seeds: &str, out: &Path, extra: &[&str]) -> Output {
    batch_command(seeds, out, extra)
        .output()
        .expect("roboloop batch")
}

fn spawn_batch(seeds: &str, out: &Path) -> Child {
    batch_command(seeds, out, &["--jobs", "1"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn batch")
}

fn sigkill(child: &mut Child) {
    let status = Command::new("kill")
        .args(["-KILL", &child.id().to_string()])
        .status()
        .expect("kill");
    assert!(status.success());
    let _ = child.wait();
}

/// Waits (at most two minutes) until `done` holds.
fn wait_for(mut done: impl FnMut() -> bool) {
    let deadline = Instant::now() + Duration::from_secs(120);
    while !done() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn lines_of(dir: &Path) -> Vec<String> {
    read(&dir.join(RUNS_FILE))
        .lines()
        .map(str::to_string)
        .collect()
}

fn seeds_of(dir: &Path) -> Vec<u64> {
    let mut seeds: Vec<u64> = read_runs(&dir.join(RUNS_FILE))
        .expect("runs")
        .records
        .iter()
        .map(|r| r.key.seed)
        .collect();
    seeds.sort_unstable();
    seeds
}

#[test]
fn open_sets_bad_lines_aside_and_keeps_every_valid_record() {
    let dir = temp("open");
    let (a, b, c) = (
        record(0, Outcome::Success),
        record(1, Outcome::Failure),
        record(2, Outcome::Success),
    );
    let torn = &line(&c)[..40];
    let original = format!("{}{GARBAGE}\n\n{}{}{torn}", line(&a), line(&b), line(&c));
    std::fs::write(dir.join(RUNS_FILE), &original).expect("write");

    let results = ResultsFile::open(&dir).expect("open");
    assert_eq!(results.records, vec![a.clone(), b.clone(), c.clone()]);
    let bad: Vec<(usize, bool)> = results.set_aside.iter().map(|l| (l.line, l.torn)).collect();
    assert_eq!(bad, vec![(2, false), (6, true)]);
    let named = results.set_aside[0].to_string();
    assert!(
        named.contains(&format!(
            "{}:2: not a run record",
            dir.join(RUNS_FILE).display()
        )),
        "{named}"
    );
    drop(results);
    assert_eq!(
        read(&dir.join(RUNS_FILE)),
        format!("{}{}{}", line(&a), line(&b), line(&c))
    );
    assert_eq!(
        read(&dir.join(CORRUPT_FILE)),
        format!("{GARBAGE}\n{torn}\n")
    );

    // A clean file is left as it is, and nothing more is set aside.
    let again = ResultsFile::open(&dir).expect("reopen");
    assert!(again.set_aside.is_empty() && again.records.len() == 3);
    assert_eq!(
        read(&dir.join(CORRUPT_FILE)),
        format!("{GARBAGE}\n{torn}\n")
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_whole_last_record_without_its_newline_is_kept() {
    let dir = temp("no-newline");
    let (a, b) = (record(0, Outcome::Success), record(1, Outcome::Success));
    let last = line(&b);
    std::fs::write(
        dir.join(RUNS_FILE),
        format!("{}{}", line(&a), last.trim_end()),
    )
    .expect("write");
    let mut results = ResultsFile::open(&dir).expect("open");
    assert_eq!(results.records.len(), 2);
    assert!(results.set_aside.is_empty());
    results
        .append(&record(2, Outcome::Success))
        .expect("append");
    drop(results);
    assert_eq!(seeds_of(&dir), vec![0, 1, 2]);
    assert!(!dir.join(CORRUPT_FILE).exists());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_held_folder_lock_refuses_naming_the_pid_and_is_released_on_drop() {
    let dir = temp("lock");
    let held = FolderLock::acquire(&dir).expect("first lock");
    let e = ResultsFile::open(&dir)
        .err()
        .expect("second open refused")
        .to_string();
    assert!(e.contains(&format!("pid {}", std::process::id())), "{e}");
    assert!(e.contains("batch.lock"), "{e}");
    drop(held);
    ResultsFile::open(&dir).expect("free again");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_last_record_of_a_key_counts() {
    let records = [
        record(0, Outcome::Error),
        record(1, Outcome::Success),
        record(0, Outcome::Success),
    ];
    let s = Summary::of(&records);
    assert_eq!(
        (s.groups[0].runs, s.groups[0].successes, s.groups[0].errors),
        (2, 2, 0)
    );
}

/// A folder whose runs.jsonl has a corrupt line 2 between valid records, and a torn end.
fn damaged_folder(name: &str) -> PathBuf {
    let dir = temp(name);
    let lines: String = (0..4).map(|s| line(&record(s, Outcome::Success))).collect();
    let (first, rest) = lines.split_at(lines.find('\n').expect("a line") + 1);
    std::fs::write(
        dir.join(RUNS_FILE),
        format!("{first}{GARBAGE}\n{rest}{{\"scen"),
    )
    .expect("write");
    dir
}

fn roboloop(args: &[&str], dirs: &[&Path]) -> Output {
    Command::new(BIN)
        .args(args)
        .args(dirs)
        .output()
        .expect("roboloop")
}

#[test]
fn merge_names_a_corrupt_line_and_skips_it_only_when_asked() {
    let dir = damaged_folder("merge");
    let out = dir.with_extension("merged");
    let refused = roboloop(&["merge", "--out"], &[&out, &dir]);
    let said = text(&refused);
    assert_eq!(refused.status.code(), Some(2), "{said}");
    assert!(
        said.contains(&format!(
            "{}:2: not a run record",
            dir.join(RUNS_FILE).display()
        )),
        "{said}"
    );
    assert!(said.contains(":6: torn last record"), "{said}");
    assert!(!out.join(RUNS_FILE).exists(), "nothing merged");

    let merged = roboloop(&["merge", "--skip-corrupt", "--out"], &[&out, &dir]);
    let said = text(&merged);
    assert!(merged.status.success(), "{said}");
    assert!(said.contains(":2: not a run record"), "{said}");
    assert_eq!(
        seeds_of(&out),
        vec![0, 1, 2, 3],
        "the records after the bad line too"
    );
    assert_eq!(
        read(&dir.join(RUNS_FILE)).lines().count(),
        6,
        "merge leaves its inputs alone"
    );
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn plot_names_a_corrupt_line_and_skips_it_only_when_asked() {
    let dir = damaged_folder("plot");
    let refused = roboloop(&["plot"], &[&dir]);
    let said = text(&refused);
    assert_eq!(refused.status.code(), Some(2), "{said}");
    assert!(
        said.contains(&format!(
            "{}:2: not a run record",
            dir.join(RUNS_FILE).display()
        )),
        "{said}"
    );
    let drawn = roboloop(&["plot", "--skip-corrupt"], &[&dir]);
    let said = text(&drawn);
    assert!(drawn.status.success(), "{said}");
    assert!(
        said.contains(":2: not a run record") && said.contains(":6: torn last record"),
        "{said}"
    );
    assert!(dir.join("figures/success_rate.png").is_file(), "{said}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_batch_keeps_the_records_after_a_corrupt_line_and_runs_nothing_twice() {
    let out = temp("corrupt-batch");
    let first = batch("0..3", &out, &["--jobs", "2"]);
    assert!(first.status.success(), "{}", text(&first));
    let before = lines_of(&out);
    assert_eq!(before.len(), 3);
    let damaged = format!("{}\n{GARBAGE}\n{}\n{}\n", before[0], before[1], before[2]);
    std::fs::write(out.join(RUNS_FILE), damaged).expect("damage");

    let resumed = batch("0..4", &out, &["--jobs", "2"]);
    let said = text(&resumed);
    assert!(resumed.status.success(), "{said}");
    assert!(
        said.contains("1 run(s) done (0 retried), 3 already in"),
        "{said}"
    );
    assert!(
        said.contains(&format!(
            "{}:2: not a run record",
            out.join(RUNS_FILE).display()
        )),
        "{said}"
    );
    let after = lines_of(&out);
    assert_eq!(
        after[..3],
        before[..],
        "the finished runs are kept byte for byte"
    );
    assert_eq!(seeds_of(&out), vec![0, 1, 2, 3], "each seed exactly once");
    assert_eq!(read(&out.join(CORRUPT_FILE)), format!("{GARBAGE}\n"));
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn a_second_batch_on_a_busy_folder_is_refused_naming_the_pid() {
    let out = temp("busy");
    let mut first = spawn_batch("0..400", &out);
    let pid = first.id().to_string();
    wait_for(|| read(&out.join("batch.lock")).trim() == pid);
    let second = batch("0..400", &out, &["--jobs", "1"]);
    sigkill(&mut first);
    let said = text(&second);
    assert_eq!(second.status.code(), Some(2), "{said}");
    assert!(
        said.contains(&format!("pid {pid}")) && said.contains("batch.lock"),
        "{said}"
    );
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn a_sigkilled_batch_resumes_with_each_seed_run_exactly_once() {
    let out = temp("killed");
    let mut child = spawn_batch("0..12", &out);
    wait_for(|| lines_of(&out).len() >= 2);
    sigkill(&mut child);
    let before = lines_of(&out);
    assert!(
        (1..12).contains(&before.len()),
        "kill came too late: {} runs",
        before.len()
    );

    // The killed batch's lock is gone with it.
    let resumed = batch("0..12", &out, &["--jobs", "2"]);
    let said = text(&resumed);
    assert!(resumed.status.success(), "{said}");
    let ran = format!(
        "{} run(s) done (0 retried), {} already in",
        12 - before.len(),
        before.len()
    );
    assert!(said.contains(&ran), "{said}");
    assert_eq!(lines_of(&out)[..before.len()], before[..]);
    assert_eq!(
        seeds_of(&out),
        (0..12).collect::<Vec<_>>(),
        "each seed exactly once"
    );
    let _ = std::fs::remove_dir_all(&out);
}

/// Rewrites the record of `seed` in `dir/runs.jsonl` as an `error` run.
fn mark_error(dir: &Path, seed: u64) {
    let lines: Vec<String> = lines_of(dir)
        .into_iter()
        .map(|l| {
            let mut v: serde_json::Value = serde_json::from_str(&l).expect("record");
            if v["seed"] == seed {
                v["outcome"] = "error".into();
                v["reason"] = "injected: the GPU went away".into();
            }
            v.to_string() + "\n"
        })
        .collect();
    std::fs::write(dir.join(RUNS_FILE), lines.concat()).expect("write");
}

#[test]
fn retry_errors_runs_error_records_again_and_supersedes_them() {
    let out = temp("retry");
    assert!(batch("0..2", &out, &["--jobs", "2"]).status.success());
    mark_error(&out, 1);

    let plain = batch("0..2", &out, &["--jobs", "2"]);
    let said = text(&plain);
    assert_eq!(plain.status.code(), Some(1), "{said}");
    assert!(
        said.contains("0 run(s) done") && said.contains("1 error run(s) not retried"),
        "{said}"
    );

    let retried = batch("0..2", &out, &["--jobs", "2", "--retry-errors"]);
    let said = text(&retried);
    assert!(retried.status.success(), "{said}");
    assert!(
        said.contains("1 run(s) done (1 retried), 1 already in"),
        "{said}"
    );
    let records = read_runs(&out.join(RUNS_FILE)).expect("runs").records;
    assert_eq!(records.len(), 3, "the error record stays, superseded");
    assert_eq!(
        (records[2].key.seed, records[2].outcome),
        (1, Outcome::Failure)
    );
    let summary: Summary = serde_json::from_str(&read(&out.join("summary.json"))).expect("summary");
    assert_eq!((summary.groups[0].runs, summary.groups[0].errors), (2, 0));

    let merged = out.with_extension("merged");
    assert!(
        roboloop(&["merge", "--out"], &[&merged, &out])
            .status
            .success()
    );
    let records = read_runs(&merged.join(RUNS_FILE)).expect("merged").records;
    assert_eq!(records.len(), 2);
    assert!(records.iter().all(|r| r.outcome != Outcome::Error));
    let _ = std::fs::remove_dir_all(&out);
    let _ = std::fs::remove_dir_all(&merged);
}
