//! A mutation fuzzer over the shipped scenes: `check` never panics or hangs, and every
//! mutant it accepts starts and runs (two simulated seconds) without a panic and without
//! being refused. A run may end early only with a named reason (a divergence).
//!
//! The suite runs a bounded number of mutants. The long run is a command
//! (`docs/results.md`, "Bad input"):
//!
//! ```text
//! ROBOLOOP_FUZZ_CASES=10000 ROBOLOOP_FUZZ_RUNS=400 ROBOLOOP_FUZZ_EXHAUSTIVE=1 \
//!     cargo test --release --test fuzz_scenarios -- --nocapture
//! ```
//!
//! `ROBOLOOP_FUZZ_EXHAUSTIVE=1` adds every number of every shipped scene replaced in turn
//! by each of `NaN`, `inf`, `1e400` and `-1e308`.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, mpsc};
use std::time::Duration;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use roboloop::Outcome;
use roboloop::engine::rig::SensorRig;
use roboloop::engine::state::RunState;
use roboloop::engine::tick::{StageTimers, tick};
use roboloop_sim::render::BackendChoice;

const NON_FINITE: [&str; 4] = ["NaN", "inf", "1e400", "-1e308"];
const EXTREMES: [&str; 12] = [
    "NaN",
    "inf",
    "-inf",
    "1e400",
    "-1e308",
    "1e308",
    "18446744073709551616",
    "0",
    "-1",
    "1e-300",
    "4294967296",
    "0.0000001",
];

fn env_usize(name: &str, default: usize) -> usize {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// The shipped scenes, name and text, in name order.
fn shipped() -> Vec<(String, String)> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .expect("scenes/")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "ron"))
        .collect();
    files.sort();
    files
        .into_iter()
        .map(|p| {
            let name = p
                .file_name()
                .expect("a file")
                .to_string_lossy()
                .into_owned();
            (name, std::fs::read_to_string(&p).expect("reads"))
        })
        .collect()
}

/// Byte spans of the number tokens of `src` (outside strings and comments).
fn number_spans(src: &str) -> Vec<(usize, usize)> {
    let b = src.as_bytes();
    let mut spans = Vec::new();
    let mut i = 0;
    while i < b.len() {
        match b[i] {
            b'"' => {
                i += 1;
                while i < b.len() && b[i] != b'"' {
                    i += if b[i] == b'\\' { 2 } else { 1 };
                }
                i += 1;
            }
            b'/' if b.get(i + 1) == Some(&b'/') => {
                while i < b.len() && b[i] != b'\n' {
                    i += 1;
                }
            }
            c if c.is_ascii_digit()
                || (c == b'-' && b.get(i + 1).is_some_and(u8::is_ascii_digit)) =>
            {
                let prev = if i == 0 { b' ' } else { b[i - 1] };
                let start = i;
                i += 1;
                while i < b.len() && (b[i].is_ascii_alphanumeric() || b"._+-".contains(&b[i])) {
                    i += 1;
                }
                if !(prev.is_ascii_alphanumeric() || prev == b'_') {
                    spans.push((start, i));
                }
            }
            _ => i += 1,
        }
    }
    spans
}

/// One random mutant of `src`.
fn mutate(src: &str, rng: &mut ChaCha8Rng) -> String {
    let spans = number_spans(src);
    let mut s = src.to_string();
    for _ in 0..rng.random_range(1..=3) {
        let kind = rng.random_range(0..10);
        let len = s.len().max(1);
        match kind {
            // A number replaced by an extreme, or scaled (mildly, or by orders of
            // magnitude).
            0..=4 if !spans.is_empty() => {
                let spans = number_spans(&s);
                if spans.is_empty() {
                    continue;
                }
                let (a, b) = spans[rng.random_range(0..spans.len())];
                let v: f64 = s[a..b].parse().unwrap_or(1.0);
                let new = match kind {
                    0 | 1 => EXTREMES[rng.random_range(0..EXTREMES.len())].to_string(),
                    2 | 3 => format!("{:?}", v * rng.random_range(0.25..4.0)),
                    _ => format!("{:?}", v * [1e3, -1.0, 1e-3, 1e6][rng.random_range(0..4)]),
                };
                s.replace_range(a..b, &new);
            }
            // A span deleted.
            5 => {
                let a = floor_char(&s, rng.random_range(0..len));
                let b = floor_char(&s, (a + rng.random_range(1..40)).min(s.len()));
                s.replace_range(a..b, "");
            }
            // A span duplicated.
            6 => {
                let a = floor_char(&s, rng.random_range(0..len));
                let b = floor_char(&s, (a + rng.random_range(1..80)).min(s.len()));
                let copy = s[a..b].to_string();
                s.insert_str(b, &copy);
            }
            // A structural character inserted.
            7 => {
                let a = floor_char(&s, rng.random_range(0..len));
                let c = ['(', ')', '[', ']', '{', '}', ',', ':', '"', '/', 'x']
                    [rng.random_range(0..11)];
                s.insert(a, c);
            }
            // A line swapped with its neighbour.
            8 => {
                let mut lines: Vec<&str> = s.lines().collect();
                if lines.len() > 2 {
                    let k = rng.random_range(0..lines.len() - 1);
                    lines.swap(k, k + 1);
                }
                s = lines.join("\n");
            }
            // Truncated.
            _ => {
                let a = floor_char(&s, rng.random_range(0..len));
                s.truncate(a);
            }
        }
    }
    s
}

fn floor_char(s: &str, mut i: usize) -> usize {
    while !s.is_char_boundary(i) {
        i -= 1;
    }
    i
}

/// What happened to one mutant.
#[derive(Debug, Default)]
struct Tally {
    tried: usize,
    rejected: usize,
    accepted: usize,
    ran: usize,
    ended_by_name: usize,
    /// Located errors that name no field (syntax errors outside any field).
    without_field: usize,
    failures: Vec<String>,
}

/// Checks one mutant file; with `run`, runs an accepted one for two simulated seconds.
fn try_one(path: &Path, label: &str, run: bool, tally: &mut Tally) {
    tally.tried += 1;
    let checked = catch_unwind(AssertUnwindSafe(|| {
        roboloop::run::preflight(path, None, &[])
    }));
    let model = match checked {
        Err(_) => {
            tally.failures.push(format!("{label}: check panicked"));
            return;
        }
        Ok(Err(e)) => {
            tally.rejected += 1;
            let text = e.to_string();
            let file = path.to_string_lossy();
            for line in text.lines() {
                // FILE:LINE:COL: [FIELD: ]MESSAGE
                let located = line.strip_prefix(&*file).is_some_and(|rest| {
                    let mut parts = rest.splitn(4, ':');
                    parts.next() == Some("")
                        && parts.next().is_some_and(|l| l.parse::<usize>().is_ok())
                        && parts.next().is_some_and(|c| c.parse::<usize>().is_ok())
                });
                if !located {
                    tally
                        .failures
                        .push(format!("{label}: an error without FILE:LINE:COL: {line}"));
                }
            }
            if let roboloop::Error::Scenario(errors) = &e {
                for e in errors.iter().filter(|e| e.field.is_none()) {
                    tally.without_field += 1;
                    if tally.without_field <= env_usize("ROBOLOOP_FUZZ_SHOW", 0) {
                        eprintln!("  (no field) {label}: {e}");
                    }
                }
            }
            return;
        }
        Ok(Ok(m)) => m,
    };
    tally.accepted += 1;
    if !run {
        return;
    }
    tally.ran += 1;
    let outcome = catch_unwind(AssertUnwindSafe(|| run_two_seconds(&model)));
    match outcome {
        Err(_) => tally.failures.push(format!("{label}: run panicked")),
        Ok(Err(e)) => tally
            .failures
            .push(format!("{label}: check accepted, run refused: {e}")),
        Ok(Ok(None)) => {}
        Ok(Ok(Some(reason))) if reason.starts_with("diverged") => tally.ended_by_name += 1,
        Ok(Ok(Some(reason))) => tally.failures.push(format!(
            "{label}: check accepted, run ended in error: {reason}"
        )),
    }
}

/// Runs the model for at most two simulated seconds; the error ending's reason, if any.
fn run_two_seconds(
    model: &roboloop::engine::model::Model,
) -> Result<Option<String>, roboloop::Error> {
    let mut state = RunState::initial(model)?;
    let mut rig = SensorRig::new(model, &state, BackendChoice::Auto)?;
    let mut timers = StageTimers::default();
    let steps = ((2.0 / model.dt_secs).ceil() as u64).min(model.total_steps);
    for _ in 0..steps {
        if let Some(ending) = tick(model, &mut state, rig.as_mut(), &mut timers) {
            return Ok((ending.outcome == Outcome::Error).then_some(ending.reason));
        }
    }
    Ok(None)
}

/// Aborts the process when one mutant takes longer than `limit` (a hang).
fn watchdog(limit: Duration) -> (Arc<AtomicU64>, mpsc::Sender<()>) {
    let beat = Arc::new(AtomicU64::new(0));
    let (stop, stopped) = mpsc::channel::<()>();
    let seen = beat.clone();
    std::thread::spawn(move || {
        let mut last = u64::MAX;
        loop {
            match stopped.recv_timeout(limit) {
                Err(mpsc::RecvTimeoutError::Timeout) => {
                    let now = seen.load(Ordering::SeqCst);
                    if now == last {
                        eprintln!("fuzz: mutant {now} took over {limit:?} (a hang)");
                        std::process::abort();
                    }
                    last = now;
                }
                _ => return,
            }
        }
    });
    (beat, stop)
}

#[test]
fn mutated_scenes_never_crash_check_and_what_check_accepts_runs() {
    let cases = env_usize("ROBOLOOP_FUZZ_CASES", 2000);
    let runs = env_usize("ROBOLOOP_FUZZ_RUNS", 24);
    let exhaustive = std::env::var("ROBOLOOP_FUZZ_EXHAUSTIVE").is_ok_and(|v| v == "1");
    // Mutants live where the shipped scenes do, relative to the assets.
    let root = Path::new(env!("CARGO_TARGET_TMPDIR")).join("fuzz_scenarios");
    let scenes = root.join("scenes");
    std::fs::create_dir_all(&scenes).expect("temp dir");
    let assets = root.join("assets");
    if !assets.exists() {
        std::os::unix::fs::symlink(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("assets"),
            &assets,
        )
        .expect("link assets");
    }
    let shipped = shipped();
    let mut mutants: Vec<(String, String)> = Vec::new();
    let mut rng = ChaCha8Rng::seed_from_u64(26);
    for k in 0..cases {
        let (name, src) = &shipped[k % shipped.len()];
        mutants.push((format!("{name}#{k}"), mutate(src, &mut rng)));
    }
    if exhaustive {
        for (name, src) in &shipped {
            for (a, b) in number_spans(src) {
                for v in NON_FINITE {
                    let mut s = src.clone();
                    s.replace_range(a..b, v);
                    mutants.push((format!("{name}@{a}={v}"), s));
                }
            }
        }
    }
    // A nesting bomb and a file of one long line.
    mutants.push(("nesting".into(), "(".repeat(35_000)));
    mutants.push((
        "nesting-list".into(),
        format!("(robots: {}", "[".repeat(10_000)),
    ));
    let (beat, stop) = watchdog(Duration::from_secs(60));
    let mut tally = Tally::default();
    let run_every = (mutants.len() / runs.max(1)).max(1);
    let path = scenes.join("mutant.ron");
    // Every `run_every`-th mutant, the next accepted one is also run (rendering makes
    // runs slow).
    let mut want_run = false;
    for (k, (label, text)) in mutants.iter().enumerate() {
        beat.store(k as u64, Ordering::SeqCst);
        std::fs::write(&path, text).expect("write mutant");
        want_run |= k % run_every == 0;
        let (ran_before, failed_before) = (tally.ran, tally.failures.len());
        try_one(&path, label, want_run && tally.ran < runs, &mut tally);
        want_run &= tally.ran == ran_before;
        if tally.failures.len() > failed_before {
            // Kept for reproduction: target/tmp/fuzz_scenarios/failures/.
            let dir = root.join("failures");
            std::fs::create_dir_all(&dir).expect("failures dir");
            let name: String = label
                .chars()
                .map(|c| {
                    if c.is_ascii_alphanumeric() || c == '.' {
                        c
                    } else {
                        '_'
                    }
                })
                .collect();
            std::fs::write(dir.join(name), text).expect("keep failing mutant");
        }
    }
    stop.send(()).ok();
    eprintln!(
        "fuzz: {} mutants, {} refused by check, {} accepted, {} run for 2 s ({} ended by \
         divergence), {} errors without a field path, {} failures",
        tally.tried,
        tally.rejected,
        tally.accepted,
        tally.ran,
        tally.ended_by_name,
        tally.without_field,
        tally.failures.len()
    );
    for f in tally.failures.iter().take(40) {
        eprintln!("  {f}");
    }
    assert!(
        tally.failures.is_empty(),
        "{} failures",
        tally.failures.len()
    );
    assert!(
        tally.accepted > 0 && tally.rejected > 0,
        "the mutator is degenerate"
    );
}
