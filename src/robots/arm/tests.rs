use super::*;
use roboloop_sim::{PhysicsSettings, WorkpieceSpec};

fn physics() -> PhysicsSettings {
    PhysicsSettings {
        dt_secs: 1.0 / 1000.0,
        contact_recycling: false,
        static_contact_hz: 300.0,
        length_unit_m: 0.01,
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
    // rapier's default length unit (1 m) is a world setting too coarse for the peg.
    let metre_tolerances = PhysicsSettings {
        length_unit_m: 1.0,
        ..physics()
    };
    assert!(
        compile(
            "arm",
            &spec,
            &metre_tolerances,
            10.0,
            None,
            Perception::GroundTruth,
            Vec::new()
        )
        .is_err_and(|e| e.to_string().contains("length_unit_m"))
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
    let mut st = initial_state(&mut world, &model, 0, seed).expect("initial state");
    let dt = physics.dt_secs;
    let mut step = 0u64;
    while st.status == TaskStatus::Running {
        control(&model, &mut st, &world, step, dt).expect("no external controller");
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

/// Every position within 0.6 mm of its true hole.
fn assert_near(positions: &[Vector3<f64>], truth: &[Vector3<f64>]) {
    for (i, (p, t)) in positions.iter().zip(truth).enumerate() {
        let off = (p - t).norm();
        assert!(off < 0.0006, "hole {i}: {} mm off", off * 1e3);
    }
}

#[test]
fn consensus_replaces_the_rim_that_disagrees_and_the_missing_one() {
    use nalgebra::{Point3, Rotation3, Unit};
    // Five coarse holes on a tilted plate; the truth is the coarse set turned 0.03 rad
    // about the plate normal and shifted 6 mm.
    let normal = Unit::new_normalize(Vector3::new(0.05, -0.02, 1.0));
    let holes = [
        [-0.10, 0.05],
        [-0.04, -0.05],
        [0.02, 0.04],
        [0.08, -0.03],
        [0.11, 0.06],
    ];
    let plate = Isometry3::from_parts(
        Translation3::new(0.5, 0.1, 0.03),
        nalgebra::UnitQuaternion::rotation_between(&Vector3::z(), &normal).expect("tilt"),
    );
    let coarse: Vec<HoleEstimate> = holes
        .iter()
        .map(|h| HoleEstimate {
            position_m: (plate * Point3::new(h[0], h[1], 0.0)).coords,
            normal,
        })
        .collect();
    let correction = plate
        * Isometry3::from_parts(
            Translation3::new(0.004, -0.0045, 0.0003),
            nalgebra::UnitQuaternion::from_rotation_matrix(&Rotation3::from_axis_angle(
                &Vector3::z_axis(),
                0.03,
            )),
        )
        * plate.inverse();
    let truth: Vec<Vector3<f64>> = coarse
        .iter()
        .map(|c| (correction * Point3::from(c.position_m)).coords)
        .collect();
    // Rims: 0.3 mm of noise on three, one 8 mm astray, one not found.
    let mut refined: Vec<Option<Vector3<f64>>> = truth.iter().copied().map(Some).collect();
    refined[0] = refined[0].map(|p| p + Vector3::new(0.0003, 0.0, 0.0));
    refined[1] = refined[1].map(|p| p + Vector3::new(0.0, -0.0003, 0.0));
    refined[2] = refined[2].map(|p| p + Vector3::new(0.008, 0.0, 0.0));
    refined[4] = None;
    let (positions, replaced) = scan::consensus(&coarse, &refined, 0.0025);
    assert_eq!(replaced, 2);
    assert_near(&positions, &truth);
    // Kept rims stay as measured.
    assert_eq!(positions[0], refined[0].expect("rim"));
    // Two rims astray out of five (a least-squares fit to all five follows them).
    let mut two_bad: Vec<Option<Vector3<f64>>> = truth.iter().copied().map(Some).collect();
    two_bad[0] = two_bad[0].map(|p| p + Vector3::new(-0.007, 0.002, 0.0));
    two_bad[4] = two_bad[4].map(|p| p + Vector3::new(0.0, 0.005, 0.0));
    let (positions, replaced) = scan::consensus(&coarse, &two_bad, 0.0025);
    assert_eq!(replaced, 2);
    assert_near(&positions, &truth);
    // Two rims cannot outvote anything: nothing changes.
    let few = [refined[0], None, refined[2], None, None];
    let (positions, replaced) = scan::consensus(&coarse, &few, 0.0025);
    assert_eq!(replaced, 0);
    assert_eq!(positions[2], refined[2].expect("rim"));
    assert_eq!(positions[4], coarse[4].position_m);
}
