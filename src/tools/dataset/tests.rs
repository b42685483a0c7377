//! Tests of the dataset tool: the protocol's seed blocks, the look randomisation, the
//! trimming of failed runs.

use super::{DatasetOptions, run_seed};
use crate::scenario::generate::Split;

#[test]
fn generated_runs_take_their_worlds_from_the_blocks_and_never_share_one() {
    let options = DatasetOptions::default();
    let test = DatasetOptions {
        test_block: true,
        ..DatasetOptions::default()
    };
    let mut seen = std::collections::BTreeMap::new();
    for run in 0..2000 {
        for (o, expected) in [(&options, None), (&test, Some(Split::Test))] {
            let (seed, split) = run_seed(run, o, true);
            let block = Split::of(seed);
            assert_eq!(split, block.name(), "run {run}: seed {seed}");
            if let Some(e) = expected {
                assert_eq!(block, e);
            }
            assert!(block != Split::Unassigned);
            if let Some(other) = seen.insert(seed, split) {
                assert_eq!(other, split, "seed {seed} in two splits");
                panic!("seed {seed} rendered twice");
            }
        }
    }
    // Hand-made scenes keep consecutive seeds, 9:1.
    assert_eq!(run_seed(9, &options, false), (9, "val"));
    assert_eq!(run_seed(3, &options, false), (3, "train"));
}

use roboloop_sim::Appearance;

use super::*;

/// A run that wrote pairs `first..` (every 0.5 s up to 6 s): kept from `from_secs`
/// on when it failed (at most `per_run`, the latest, renumbered after the earlier
/// runs' pairs), deleted otherwise.
fn run_end(keep: bool, from_secs: f64, per_run: usize) -> (Vec<ManifestEntry>, Vec<String>) {
    let dir = std::env::temp_dir().join(format!(
        "roboloop-keep-run-end-{}-{keep}-{from_secs}-{per_run}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&dir);
    for sub in ["images", "labels"] {
        std::fs::create_dir_all(dir.join(sub)).expect("temp dir");
    }
    let entry = |k: usize, t: f64| ManifestEntry {
        image: format!("images/{k:06}.png"),
        label: format!("labels/{k:06}.png"),
        scenario: "s.ron".into(),
        seed: 7,
        time_secs: t,
        split: "train".into(),
    };
    let mut frames = vec![entry(0, 0.0), entry(1, 0.5)];
    for k in 2..14 {
        let e = entry(k, 0.5 * (k - 2) as f64);
        for f in [&e.image, &e.label] {
            std::fs::write(dir.join(f), format!("{k}")).expect("write");
        }
        frames.push(e);
    }
    let options = DatasetOptions {
        frames: 100,
        frames_per_run: per_run,
        ..DatasetOptions::default()
    };
    keep_run_end(&mut frames, 2, keep, from_secs, &options, &dir).expect("trim");
    let mut files: Vec<String> = std::fs::read_dir(dir.join("images"))
        .expect("read")
        .map(|e| {
            let p = e.expect("entry").path();
            let body = std::fs::read_to_string(&p).expect("read");
            format!(
                "{}={body}",
                p.file_name().unwrap_or_default().to_string_lossy()
            )
        })
        .collect();
    files.sort();
    let _ = std::fs::remove_dir_all(&dir);
    (frames, files)
}

#[test]
fn before_failure_keeps_a_failed_runs_last_seconds_renumbered_and_deletes_the_rest() {
    // Failed: the pairs from 4 s on (4.0, 4.5, 5.0, 5.5), renumbered 2..6.
    let (frames, files) = run_end(true, 4.0, 20);
    let times: Vec<f64> = frames.iter().map(|f| f.time_secs).collect();
    assert_eq!(times, [0.0, 0.5, 4.0, 4.5, 5.0, 5.5]);
    assert_eq!(frames[5].image, "images/000005.png");
    assert_eq!(frames[5].label, "labels/000005.png");
    assert_eq!(
        files,
        [
            "000002.png=10",
            "000003.png=11",
            "000004.png=12",
            "000005.png=13"
        ]
    );
    // At most `frames_per_run`, the latest.
    let (frames, files) = run_end(true, 0.0, 3);
    assert_eq!(frames.len(), 5);
    assert_eq!(files, ["000002.png=11", "000003.png=12", "000004.png=13"]);
    // A run that did not fail leaves nothing.
    let (frames, files) = run_end(false, 0.0, 20);
    assert_eq!(frames.len(), 2);
    assert!(files.is_empty(), "{files:?}");
}

fn corridor() -> scenario::Scenario {
    scenario::load(Path::new("scenes/mr_corridor.ron")).expect("loads")
}

#[test]
fn wide_colours_off_changes_nothing() {
    let mut sc = corridor();
    widen_colours(&mut sc, 7, &DatasetOptions::default());
    assert_eq!(sc, corridor());
}

#[test]
fn wide_colours_redraw_every_look_from_the_seed() {
    let options = DatasetOptions {
        wide_colours: 1.0,
        ..Default::default()
    };
    let (mut a, mut b, mut c) = (corridor(), corridor(), corridor());
    widen_colours(&mut a, 7, &options);
    widen_colours(&mut b, 7, &options);
    widen_colours(&mut c, 8, &options);
    assert_eq!(a, b, "the same seed draws the same looks");
    assert_ne!(a, c, "another seed draws others");
    let before = corridor();
    let looks = |s: &scenario::Scenario| -> Vec<Appearance> {
        let w = &s.world;
        w.obstacles
            .iter()
            .map(|o| o.appearance)
            .chain(w.walls.iter().map(|w| w.appearance))
            .collect()
    };
    let allowed: Vec<TextureKind> = WIDE_TEXTURES
        .iter()
        .chain(&options.floor_textures)
        .copied()
        .collect();
    for (new, old) in looks(&a).iter().zip(looks(&before)) {
        assert_ne!(new.color, old.color);
        assert!(allowed.contains(&new.texture), "{:?}", new.texture);
        assert!(new.color.iter().all(|v| (0.02..=0.98).contains(v)));
    }
    // Only looks change: the layout and everything else stay.
    a.world
        .obstacles
        .iter_mut()
        .zip(&before.world.obstacles)
        .for_each(|(n, o)| n.appearance = o.appearance);
    a.world
        .walls
        .iter_mut()
        .zip(&before.world.walls)
        .for_each(|(n, o)| n.appearance = o.appearance);
    assert_eq!(a, before);
}
