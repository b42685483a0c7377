//! Protects the peg-in-hole state machine end to end in a toy world (no physics engine): a
//! flat part with chamfered holes whose true positions differ from the estimates by a few
//! millimetres, a position-servoed tool (first-order lag plus servo compliance) and spring
//! contacts that report the wrist force. The controller must find and fill every hole and
//! the world's [`InsertionCriterion`] (depth AND lateral error within the clearance) must
//! agree; with an estimate error larger than the search disc it must report a failure.

use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector2, Vector3};
use roboloop_control::arm::{
    HoleEstimate, HoleOutcome, InsertionCriterion, PegInHoleController, PegInHoleInput,
    PegInHoleParams, PegPhase,
};

const SURFACE_Z_M: f64 = 0.1;
const CLEARANCE_M: f64 = 0.0005;
const CHAMFER_M: f64 = 0.001;
const HOLE_DEPTH_M: f64 = 0.03;
/// Contact stiffness, N/m.
const K_CONTACT: f64 = 1e5;
/// Servo stiffness of the position-controlled tool at the tip, N/m.
const K_SERVO: f64 = 2e4;
/// Servo lag, seconds.
const TAU_SERVO: f64 = 0.01;

struct ToyWorld {
    holes: Vec<Vector2<f64>>,
    /// Where the servo holds the tip without contact (lags the command).
    servo_tip: Vector3<f64>,
    tip: Vector3<f64>,
    force: Vector3<f64>,
}

impl ToyWorld {
    /// Surface height (relative to the top face) under lateral offset `r` from a hole axis.
    fn height(r: f64) -> f64 {
        if r <= CLEARANCE_M {
            -HOLE_DEPTH_M
        } else if r < CLEARANCE_M + CHAMFER_M {
            -(CLEARANCE_M + CHAMFER_M - r)
        } else {
            0.0
        }
    }

    fn step(&mut self, cmd_tip: Vector3<f64>, dt: f64) {
        self.servo_tip += (cmd_tip - self.servo_tip) * (1.0 - (-dt / TAU_SERVO).exp());
        let hole = *self
            .holes
            .iter()
            .min_by(|a, b| {
                let da = (self.servo_tip.xy() - *a).norm();
                let db = (self.servo_tip.xy() - *b).norm();
                da.total_cmp(&db)
            })
            .expect("holes");
        let rel = self.servo_tip.xy() - hole;
        let r = rel.norm();
        let radial = if r > 1e-12 { rel / r } else { Vector2::zeros() };
        let z_c = self.servo_tip.z - SURFACE_Z_M;
        let inside = self.tip.z - SURFACE_Z_M < -CHAMFER_M;
        let k_series = K_SERVO * K_CONTACT / (K_SERVO + K_CONTACT);
        let mut tip = self.servo_tip;
        let mut force = Vector3::zeros();
        if inside && r > CLEARANCE_M {
            // In the bore: the wall holds the tip at the clearance radius.
            let wall = hole + radial * CLEARANCE_M;
            tip.x = wall.x;
            tip.y = wall.y;
            let push = -radial * k_series * (r - CLEARANCE_M);
            force.x = push.x;
            force.y = push.y;
            let h = -HOLE_DEPTH_M;
            if z_c < h {
                force.z = k_series * (h - z_c);
                tip.z = SURFACE_Z_M + h - force.z / K_CONTACT;
            }
        } else {
            let h = Self::height(r);
            if z_c < h {
                let fz = k_series * (h - z_c);
                tip.z = SURFACE_Z_M + h - fz / K_CONTACT;
                force.z = fz;
                if r > CLEARANCE_M && r < CLEARANCE_M + CHAMFER_M {
                    // 45-degree chamfer: the normal pushes towards the axis as hard as up.
                    force.x = -radial.x * fz;
                    force.y = -radial.y * fz;
                }
            }
        }
        self.tip = tip;
        self.force = force;
    }
}

fn down() -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
}

struct Outcome {
    reports: Vec<(HoleOutcome, f64, bool, f64, f64)>,
    max_force_n: f64,
    secs: f64,
}

/// Runs the controller against the toy world; for every hole the controller calls inserted,
/// the world checks depth and lateral error against the true hole.
fn run(true_holes: &[Vector2<f64>], estimates: &[Vector2<f64>], max_secs: f64) -> Outcome {
    let params = PegInHoleParams::default();
    let flange_from_tip = params.flange_from_tip;
    let holes = estimates
        .iter()
        .map(|e| HoleEstimate {
            position_m: Vector3::new(e.x, e.y, SURFACE_Z_M),
            normal: Unit::new_normalize(Vector3::z()),
        })
        .collect();
    let mut ctrl = PegInHoleController::new(params, holes);
    let start = Vector3::new(0.45, -0.05, SURFACE_Z_M + 0.1);
    let mut world = ToyWorld {
        holes: true_holes.to_vec(),
        servo_tip: start,
        tip: start,
        force: Vector3::zeros(),
    };
    let criterion = InsertionCriterion {
        depth_m: 0.019,
        clearance_m: CLEARANCE_M,
        penetration_tolerance_m: 0.0002,
    };
    let dt = 1.0 / 240.0;
    let mut checks = Vec::new();
    let mut prev = ctrl.phase();
    let mut t = 0.0;
    let mut max_force_n = 0.0_f64;
    let mut rotation = down();
    while ctrl.phase() != PegPhase::Done && t < max_secs {
        let tip_pose = Isometry3::from_parts(Translation3::from(world.tip), rotation);
        let input = PegInHoleInput {
            time_secs: t,
            base_from_flange: tip_pose * flange_from_tip.inverse(),
            wrist_force_n: world.force,
        };
        let desired = ctrl.step(&input, dt);
        let desired_tip = desired * flange_from_tip;
        rotation = desired_tip.rotation;
        world.step(desired_tip.translation.vector, dt);
        max_force_n = max_force_n.max(world.force.norm());
        if prev == PegPhase::Insert && ctrl.phase() == PegPhase::Retract {
            let hole = true_holes[ctrl.current_hole()];
            let depth = SURFACE_Z_M - world.tip.z;
            let lateral = (world.tip.xy() - hole).norm();
            checks.push((depth, lateral, criterion.inserted(depth, lateral)));
        }
        prev = ctrl.phase();
        t += dt;
    }
    let reports = ctrl
        .reports()
        .iter()
        .map(|r| {
            let inserted = r.outcome == HoleOutcome::Inserted;
            let (depth, lateral, ok) = if inserted {
                checks.remove(0)
            } else {
                (0.0, 0.0, false)
            };
            println!(
                "hole {}: {:?}, search {:.2} s, depth {:.1} mm, lateral {:.2} mm, world says {}",
                r.hole,
                r.outcome,
                r.search_time_secs,
                depth * 1e3,
                lateral * 1e3,
                ok
            );
            (r.outcome, r.search_time_secs, ok, depth, lateral)
        })
        .collect();
    Outcome {
        reports,
        max_force_n,
        secs: t,
    }
}

#[test]
fn finds_and_fills_holes_despite_estimate_errors() {
    let true_holes = [
        Vector2::new(0.50, 0.00),
        Vector2::new(0.50, 0.06),
        Vector2::new(0.56, 0.03),
    ];
    // Errors of 0 mm (straight in), 2.3 mm (the paper's mean after the CNN), 4.1 mm.
    let errors = [
        Vector2::new(0.0, 0.0),
        Vector2::new(0.0016, -0.0016),
        Vector2::new(-0.0035, 0.002),
    ];
    let estimates: Vec<_> = true_holes.iter().zip(&errors).map(|(h, e)| h + e).collect();
    let out = run(&true_holes, &estimates, 400.0);
    println!(
        "done in {:.1} s simulated, max contact force {:.1} N",
        out.secs, out.max_force_n
    );
    assert_eq!(out.reports.len(), 3);
    for (outcome, _, ok, _, _) in &out.reports {
        assert_eq!(*outcome, HoleOutcome::Inserted);
        assert!(*ok, "the world's criterion agrees");
    }
    assert!(out.max_force_n < 40.0);
}

#[test]
fn reports_a_failed_search_when_the_estimate_is_far_off() {
    let true_holes = [Vector2::new(0.50, 0.0)];
    // 40 mm off: outside the Lissajous amplitudes (17.5 x 24.5 mm).
    let estimates = [Vector2::new(0.54, 0.0)];
    let out = run(&true_holes, &estimates, 200.0);
    assert_eq!(out.reports.len(), 1);
    assert_eq!(out.reports[0].0, HoleOutcome::SearchTimedOut);
}

#[test]
fn arm_ik_tracks_the_approach_until_contact() {
    use roboloop_control::arm::{ArmModel, DifferentialIk, IkParams};
    // The full chain with the Panda in the loop: desired flange -> one IK step per tick ->
    // joint angles (ideal joint servos) -> FK -> measured flange. A stiff floor at the
    // hole's surface gives the contact force.
    let model = ArmModel::panda();
    let ik = DifferentialIk::new(model.clone(), IkParams::default());
    let params = PegInHoleParams::default();
    let flange_from_tip = params.flange_from_tip;
    let hole = HoleEstimate {
        position_m: Vector3::new(0.5, 0.1, SURFACE_Z_M),
        normal: Unit::new_normalize(Vector3::z()),
    };
    let mut ctrl = PegInHoleController::new(params, vec![hole]);
    let mut q = ArmModel::ready_posture();
    let dt = 1.0 / 240.0;
    let mut worst_tracking_m = 0.0_f64;
    let mut t = 0.0;
    while ctrl.phase() != PegPhase::Search && t < 20.0 {
        let flange = model.flange_pose(&q);
        let tip_z = (flange * flange_from_tip).translation.z;
        let force = Vector3::new(0.0, 0.0, (K_CONTACT * (SURFACE_Z_M - tip_z)).max(0.0));
        let input = PegInHoleInput {
            time_secs: t,
            base_from_flange: flange,
            wrist_force_n: force,
        };
        let desired = ctrl.step(&input, dt);
        q = ik.step(&q, &desired);
        assert!(model.within_limits(&q));
        let reached = model.flange_pose(&q);
        if t > 0.5 {
            worst_tracking_m = worst_tracking_m
                .max((reached.translation.vector - desired.translation.vector).norm());
        }
        t += dt;
    }
    let tip = (model.flange_pose(&q) * flange_from_tip).translation.vector;
    println!(
        "contact after {t:.2} s, tip at ({:.4}, {:.4}, {:.4}), worst one-step IK tracking {:.2e} m",
        tip.x, tip.y, tip.z, worst_tracking_m
    );
    assert_eq!(ctrl.phase(), PegPhase::Search);
    assert!((tip.xy() - Vector2::new(0.5, 0.1)).norm() < 1e-3);
    assert!(worst_tracking_m < 1e-3);
}
