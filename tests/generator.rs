//! Generated rooms: the same seed gives the same world byte for byte, every start has a
//! collision-free path to its goal on the true map, and the library's parts all occur.

use std::collections::BTreeSet;
use std::path::Path;

use roboloop::engine::state::RunState;
use roboloop::scenario::generate::{self, Split};

const TEMPLATE: &str = "scenes/gen_rooms.ron";

fn expanded(seed: u64) -> roboloop::scenario::Scenario {
    let mut template = roboloop::scenario::load(Path::new(TEMPLATE)).expect("template loads");
    template.seed = seed;
    generate::expand(&template, Path::new(TEMPLATE)).expect("expands")
}

#[test]
fn the_same_seed_gives_the_same_world_byte_for_byte() {
    for seed in [0, 17, Split::VALIDATION.start + 3] {
        let a = generate::to_ron(&expanded(seed)).expect("ron");
        let b = generate::to_ron(&expanded(seed)).expect("ron");
        assert_eq!(a, b, "seed {seed}");
    }
    assert_ne!(
        generate::to_ron(&expanded(1)).expect("ron"),
        generate::to_ron(&expanded(2)).expect("ron")
    );
}

#[test]
fn a_written_world_reads_back_as_the_same_scenario() {
    let s = expanded(42);
    let text = generate::to_ron(&s).expect("ron");
    let back = roboloop::scenario::parse_str(&text, Path::new(TEMPLATE)).expect("parses");
    assert_eq!(back, s);
    assert!(back.generator.is_none());
}

#[test]
fn every_start_has_a_path_to_its_goal_on_the_true_map() {
    // A* on the rapier world (the reference path every navigation run reports) from the
    // start to the goal, in train, validation and test worlds alike.
    let seeds = (0..12)
        .chain(Split::VALIDATION.start..Split::VALIDATION.start + 6)
        .chain(Split::TEST.start..Split::TEST.start + 6);
    for seed in seeds {
        let model = roboloop::prepare(Path::new(TEMPLATE), Some(seed)).expect("the world compiles");
        let state = RunState::initial(&model).expect("the world builds");
        let rover = state.robots[0].as_rover().expect("a rover");
        let optimal = rover.metrics.optimal_path_length_m;
        assert!(
            optimal.is_some_and(|d| d > 0.0),
            "seed {seed}: no collision-free path from the start to the goal"
        );
    }
}

#[test]
fn the_library_and_the_layouts_all_occur() {
    let mut kinds = BTreeSet::new();
    let mut wall_counts = BTreeSet::new();
    for seed in 0..60 {
        let s = expanded(seed);
        wall_counts.insert(s.world.walls.len());
        for o in &s.world.obstacles {
            let kind: String = o
                .name
                .chars()
                .take_while(|c| c.is_ascii_alphabetic())
                .collect();
            kinds.insert(kind);
        }
        let ground = s.world.ground.as_ref().expect("a ground");
        assert!(
            ground.size_m.iter().all(|&d| (2.0..=9.5).contains(&d)),
            "{ground:?}"
        );
        let lights = s.lights.directional.len();
        assert!((1..=3).contains(&lights), "seed {seed}: {lights} lights");
    }
    for kind in [
        "box", "cylinder", "ball", "capsule", "pole", "step", "table", "chair", "mesh", "rug",
    ] {
        assert!(kinds.contains(kind), "no {kind} in 60 worlds: {kinds:?}");
    }
    // A rectangle has 4 walls, an L 6, corridors and T-junctions more.
    assert!(wall_counts.contains(&4), "{wall_counts:?}");
    assert!(wall_counts.contains(&6), "{wall_counts:?}");
    assert!(wall_counts.iter().any(|&n| n >= 8), "{wall_counts:?}");
}

#[test]
fn generated_roads_vary_their_width_surface_and_terrain_from_the_seed() {
    let path = Path::new("scenes/gen_roads.ron");
    let mut template = roboloop::scenario::load(path).expect("template loads");
    let mut widths = BTreeSet::new();
    let mut looks = BTreeSet::new();
    for seed in 0..24 {
        template.seed = seed;
        let a = generate::expand(&template, path).expect("expands");
        let b = generate::expand(&template, path).expect("expands");
        assert_eq!(a, b, "seed {seed}");
        let road = a.world.road.as_ref().expect("a road");
        assert!((3.5..=7.0).contains(&road.width_m));
        widths.insert((road.width_m * 100.0) as i64);
        looks.insert(format!(
            "{:?}/{:?}",
            road.surface_texture, road.terrain_texture
        ));
        // It flies: the road builds and the model compiles.
        roboloop::prepare(path, Some(seed)).expect("compiles");
    }
    assert!(widths.len() > 20, "{widths:?}");
    assert!(looks.len() >= 4, "{looks:?}");
}
