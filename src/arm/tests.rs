use super::*;
use roboloop_sim::PhysicsSettings;

fn physics() -> PhysicsSettings {
    PhysicsSettings {
        dt_secs: 1.0 / 1000.0,
        contact_recycling: false,
        static_contact_hz: 300.0,
        ..PhysicsSettings::default()
    }
}

#[test]
fn compile_refuses_physics_that_cannot_insert() {
    let spec = ArmTaskSpec::default();
    assert!(
        compile(
            "arm",
            &spec,
            &physics(),
            10.0,
            None,
            Perception::GroundTruth,
            Vec::new()
        )
        .is_ok()
    );
    let recycling = PhysicsSettings {
        contact_recycling: true,
        ..physics()
    };
    assert!(
        compile(
            "arm",
            &spec,
            &recycling,
            10.0,
            None,
            Perception::GroundTruth,
            Vec::new()
        )
        .is_err()
    );
    let coarse = PhysicsSettings {
        dt_secs: 1.0 / 240.0,
        ..physics()
    };
    assert!(
        compile(
            "arm",
            &spec,
            &coarse,
            10.0,
            None,
            Perception::GroundTruth,
            Vec::new()
        )
        .is_err()
    );
}

/// Runs the whole loop on `spec` with `seed` until the task ends; the metrics.
fn run(spec: &ArmTaskSpec, seed: u64) -> (std::collections::BTreeMap<String, f64>, ArmState) {
    let physics = physics();
    let model = compile(
        "arm",
        spec,
        &physics,
        90.0,
        None,
        Perception::GroundTruth,
        Vec::new(),
    )
    .expect("compile");
    let mut world = SimWorld::new(&physics);
    let mut st = initial_state(&mut world, &model, seed).expect("initial state");
    let dt = physics.dt_secs;
    let mut step = 0u64;
    while st.status == TaskStatus::Running {
        control(&model, &mut st, &world, step, dt);
        actuate(&mut st, &mut world);
        world.step();
        step += 1;
        evaluate(&model, &mut st, &world, step, dt);
    }
    let m = metrics(&st);
    eprintln!("{m:?} {:?}", st.status);
    (m, st)
}

/// The closed loop on one hole of the default workpiece (estimate error ~N(0, 1 mm)
/// per axis; seed 4 draws 1.9 mm): inserted, judged against the truth.
#[test]
fn the_loop_inserts_a_peg() {
    let spec = ArmTaskSpec {
        workpiece: WorkpieceSpec {
            holes_m: vec![[-0.04, -0.05]],
            ..WorkpieceSpec::default()
        },
        ..ArmTaskSpec::default()
    };
    let (m, st) = run(&spec, 4);
    assert!(
        matches!(st.status, TaskStatus::Succeeded(_)),
        "{:?}",
        st.status
    );
    assert_eq!(m["holes_inserted"], 1.0);
}

/// All five holes of the default workpiece, in one run per seed (`ARM_SEEDS`, default
/// 1): prints the metrics.
#[test]
#[ignore = "measurement: ~15 s per seed"]
fn the_loop_over_five_holes() {
    let seeds: u64 = std::env::var("ARM_SEEDS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1);
    let spec = ArmTaskSpec::default();
    let mut inserted = 0.0;
    for seed in 0..seeds {
        let (m, _) = run(&spec, seed);
        inserted += m["holes_inserted"];
    }
    eprintln!("{inserted} of {} inserted", 5 * seeds);
}
