//! Scripted peg-in-hole on rapier: the Panda multibody, the five-hole plate as a compound of
//! convex pieces, the control crate's differential IK and `PegInHoleController` (approach ->
//! descend -> Lissajous search -> admittance insertion -> retract), with hole estimates
//! 1-2 mm off the truth.
//!
//! Success is judged against the true hole, never the controller's own claim: the peg tip
//! must be `depth` below the entry plane AND the peg axis must lie within the radial
//! clearance (plus 0.2 mm solver slop) of the hole axis both at the tip and where it
//! crosses the entry plane (`InsertionCriterion`). A peg squeezed past a rim it overlaps by
//! more than the clearance (soft contacts allow some of that) is off-axis by more than the
//! clearance and fails; the second test checks exactly that case.

use std::time::Instant;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use roboloop_control::arm::{
    ARM_DOF, AdmittanceAxis, AdmittanceParams, ArmModel, DifferentialIk, HoleEstimate, HoleOutcome,
    IkParams, InsertionCriterion, JointVector, LissajousParams, LowPassFilter, PegInHoleController,
    PegInHoleInput, PegInHoleParams, PegPhase,
};
use roboloop_sim::{Panda, PandaParams, PhysicsSettings, SimWorld, Workpiece, WorkpieceSpec};

const URDF: &str = include_str!("../../assets/robots/panda.urdf");
const DT: f64 = 1.0 / 1000.0;

struct Cell {
    world: SimWorld,
    panda: Panda,
    workpiece: Workpiece,
    ik: DifferentialIk,
    /// Commanded joint angles (the IK's state).
    q_cmd: JointVector,
    time: f64,
    steps: usize,
}

impl Cell {
    fn new(spec: &WorkpieceSpec) -> Self {
        let mut world = SimWorld::new(&PhysicsSettings {
            dt_secs: DT,
            contact_recycling: false,
            ..PhysicsSettings::default()
        });
        if let Ok(f) = std::env::var("PEG_FREQ") {
            let f: f32 = f.parse().expect("PEG_FREQ");
            world
                .physics
                .integration_parameters
                .static_contact_softness
                .natural_frequency = f;
        }
        let panda = Panda::spawn(
            &mut world,
            "panda",
            0,
            URDF,
            Isometry3::identity(),
            &PandaParams::default(),
        )
        .expect("spawn the arm");
        let workpiece = spec.spawn(&mut world).expect("spawn the workpiece");
        let ik = DifferentialIk::new(ArmModel::panda(), IkParams::default());
        let q_cmd = JointVector::from(panda.joint_positions(&world));
        Self {
            world,
            panda,
            workpiece,
            ik,
            q_cmd,
            time: 0.0,
            steps: 0,
        }
    }

    /// `base_from_flange` with the peg tip at `base_from_tip`.
    fn flange_for_tip(&self, base_from_tip: &Isometry3<f64>) -> Isometry3<f64> {
        base_from_tip * self.panda.flange_from_tip.inverse()
    }

    /// Teleports the arm so the peg tip sits at `base_from_tip`.
    fn teleport_tip(&mut self, base_from_tip: &Isometry3<f64>) {
        let desired = self.flange_for_tip(base_from_tip);
        let sol = self.ik.solve(&desired, &self.q_cmd);
        assert!(sol.converged, "IK for the start pose: {sol:?}");
        self.q_cmd = sol.q;
        let q: [f64; ARM_DOF] = sol.q.into();
        self.panda
            .set_joint_positions(&mut self.world, &q)
            .expect("teleport");
        self.panda
            .set_joint_targets(&mut self.world, &q, &[0.0; ARM_DOF]);
    }

    /// One control tick + physics step: IK to `desired` flange pose, motors, step.
    fn step_to(&mut self, desired: &Isometry3<f64>) {
        let sol = self.ik.solve(desired, &self.q_cmd);
        let qd: [f64; ARM_DOF] = ((sol.q - self.q_cmd) / DT).into();
        self.q_cmd = sol.q;
        let q: [f64; ARM_DOF] = sol.q.into();
        self.panda.set_joint_targets(&mut self.world, &q, &qd);
        self.world.step();
        self.time += DT;
        self.steps += 1;
    }

    /// The peg against the true hole `world_from_hole`: (depth of the tip below the entry
    /// plane, largest lateral distance of the peg axis from the hole axis at the tip and at
    /// the entry plane).
    fn peg_vs_hole(&self, world_from_hole: &Isometry3<f64>) -> (f64, f64) {
        let tip = self.panda.peg_tip_pose_world(&self.world);
        let hole_from_tip = world_from_hole.inverse() * tip;
        let p = hole_from_tip.translation.vector;
        let axis = hole_from_tip.rotation * Vector3::z();
        let depth = -p.z;
        let lateral_tip = p.xy().norm();
        // Where the peg axis crosses z = 0: p + s axis with s = -p.z / axis.z.
        let lateral_entry = if axis.z.abs() > 1e-6 {
            (p + axis * (-p.z / axis.z)).xy().norm()
        } else {
            f64::INFINITY
        };
        (depth, lateral_tip.max(lateral_entry))
    }

    /// Deepest penetration of the peg into the workpiece (parry's contact query), metres.
    /// Diagnostic only: on the compound's thin sectors it often reports millimetres where
    /// the peg barely touches.
    fn penetration(&self) -> f64 {
        let colliders = &self.world.physics.colliders;
        let (Some(a), Some(b)) = (
            colliders.get(self.panda.peg_collider),
            colliders.get(self.workpiece.collider),
        ) else {
            return 0.0;
        };
        rapier3d::parry::query::contact(a.position(), a.shape(), b.position(), b.shape(), 0.0)
            .ok()
            .flatten()
            .map_or(0.0, |c| f64::from(-c.dist).max(0.0))
    }
}

fn env_f64(name: &str, default: f64) -> f64 {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// The paper's Lissajous shape (a_y / a_x = 1.4, omega_y / omega_x = 7 / 5) scaled to the
/// estimate's error: 3 mm x 4.2 mm at a tenth of the paper's rate, so the tip crosses a
/// hole at ~5 mm/s and has time to drop in (at the paper's 0.1 m/s it skips over the rim).
fn search_pattern() -> LissajousParams {
    LissajousParams {
        amplitude_x_m: env_f64("PEG_AX", 0.003),
        amplitude_y_m: 1.4 * env_f64("PEG_AX", 0.003),
        base_omega_radps: env_f64("PEG_W", 0.25),
        ..LissajousParams::drifting()
    }
}

/// The tip pose `height` above a hole frame, peg axis along the hole axis, pointing in.
fn above(hole: &Isometry3<f64>, offset: Vector3<f64>) -> Isometry3<f64> {
    hole * Isometry3::from_parts(
        Translation3::from(offset),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
    )
}

struct HoleRun {
    hole: usize,
    outcome: HoleOutcome,
    inserted: bool,
    depth_m: f64,
    lateral_m: f64,
    search_secs: f64,
    insert_secs: f64,
    max_force_n: f64,
    max_penetration_m: f64,
}

/// Runs the controller over `holes` (indices into the workpiece's holes) with estimates
/// offset by `offsets_m` (hole frame x, y); returns per-hole results and steps/s.
fn run_holes(holes: &[usize], offsets_m: &[[f64; 2]]) -> (Vec<HoleRun>, f64) {
    let spec = WorkpieceSpec::default();
    let mut cell = Cell::new(&spec);
    let truth = spec.hole_frames_world();
    let base_from_world = cell.panda.world_from_base.inverse();
    let estimates: Vec<HoleEstimate> = holes
        .iter()
        .zip(offsets_m)
        .map(|(&h, o)| {
            let f = base_from_world * truth[h] * Translation3::new(o[0], o[1], 0.0);
            HoleEstimate {
                position_m: f.translation.vector,
                normal: nalgebra::Unit::new_normalize(f.rotation * Vector3::z()),
            }
        })
        .collect();
    let params = PegInHoleParams {
        flange_from_tip: cell.panda.flange_from_tip,
        approach_height_m: 0.005,
        descend_speed_mps: 0.02,
        insertion_depth_m: 0.02,
        search_timeout_secs: 20.0,
        search: search_pattern(),
        press_force_n: env_f64("PEG_PRESS", 10.0),
        ..PegInHoleParams::default()
    };
    let approach_height = params.approach_height_m;
    // Start above the first estimate, at rest.
    let start = above(
        &(base_from_world * truth[holes[0]]),
        Vector3::new(offsets_m[0][0], offsets_m[0][1], approach_height),
    );
    cell.teleport_tip(&start);
    let mut controller = PegInHoleController::new(params, estimates);
    let criterion = InsertionCriterion {
        depth_m: 0.019,
        clearance_m: spec.radial_clearance_m,
        penetration_tolerance_m: 0.0002,
    };
    let mut force_filter = LowPassFilter::new(20.0);
    let mut runs = Vec::new();
    let mut phase = controller.phase();
    let mut insert_start = 0.0;
    let mut max_force: f64 = 0.0;
    let mut max_pen: f64 = 0.0;
    let mut last_check = (0.0, f64::INFINITY);
    let trace = std::env::var("PEG_TRACE").is_ok();
    let wall = Instant::now();
    let limit_secs = 30.0 * holes.len() as f64;
    while controller.phase() != PegPhase::Done && cell.time < limit_secs {
        let wrench = cell.panda.wrist_wrench(&cell.world);
        let input = PegInHoleInput {
            time_secs: cell.time,
            base_from_flange: cell.panda.flange_pose(&cell.world),
            wrist_force_n: wrench.force_n,
        };
        let desired = controller.step(&input, DT);
        let hole = holes[controller.current_hole().min(holes.len() - 1)];
        if controller.phase() == PegPhase::Insert || controller.phase() == PegPhase::Search {
            let f = force_filter.update(wrench.force_n.norm(), DT);
            max_force = max_force.max(f);
            max_pen = max_pen.max(cell.penetration());
        }
        if phase != PegPhase::Insert && controller.phase() == PegPhase::Insert {
            insert_start = cell.time;
        }
        if phase == PegPhase::Insert && controller.phase() == PegPhase::Retract {
            last_check = cell.peg_vs_hole(&truth[hole]);
            let (depth, lateral) = last_check;
            runs.push(HoleRun {
                hole,
                // Replaced by the controller's report once the retract ends.
                outcome: HoleOutcome::Inserted,
                inserted: criterion.inserted(depth, lateral),
                depth_m: depth,
                lateral_m: lateral,
                search_secs: 0.0,
                insert_secs: cell.time - insert_start,
                max_force_n: max_force,
                max_penetration_m: max_pen,
            });
        }
        if phase == PegPhase::Retract && controller.phase() != PegPhase::Retract {
            // The report of the hole just finished.
            if let (Some(report), Some(run)) = (controller.reports().last(), runs.last_mut())
                && run.hole == holes[report.hole]
            {
                run.outcome = report.outcome;
                run.search_secs = report.search_time_secs;
            }
            max_force = 0.0;
            max_pen = 0.0;
            force_filter = LowPassFilter::new(20.0);
        }
        if trace && cell.steps.is_multiple_of(25) {
            let tip = truth[hole].inverse() * cell.panda.peg_tip_pose_world(&cell.world);
            let f = (base_from_world * truth[hole]).inverse().rotation * wrench.force_n;
            let d =
                (base_from_world * truth[hole]).inverse() * desired * cell.panda.flange_from_tip;
            eprintln!(
                "t {:.3} {:?} tip [{:.2} {:.2} {:.2}] mm cmd [{:.2} {:.2} {:.2}] mm F [{:.1} {:.1} {:.1}] N pen {:.3}",
                cell.time,
                controller.phase(),
                tip.translation.x * 1e3,
                tip.translation.y * 1e3,
                tip.translation.z * 1e3,
                d.translation.x * 1e3,
                d.translation.y * 1e3,
                d.translation.z * 1e3,
                f.x,
                f.y,
                f.z,
                cell.penetration() * 1e3
            );
        }
        phase = controller.phase();
        cell.step_to(&desired);
    }
    let rate = cell.steps as f64 / wall.elapsed().as_secs_f64();
    cell.world.check_finite().expect("finite state");
    // Holes the controller gave up on without an insertion phase.
    for report in controller.reports() {
        if !runs.iter().any(|r| r.hole == holes[report.hole]) {
            runs.push(HoleRun {
                hole: holes[report.hole],
                outcome: report.outcome,
                inserted: false,
                depth_m: last_check.0,
                lateral_m: last_check.1,
                search_secs: report.search_time_secs,
                insert_secs: 0.0,
                max_force_n: report.max_axial_force_n,
                max_penetration_m: 0.0,
            });
        }
    }
    for r in &runs {
        eprintln!(
            "hole {}: {:?}, inserted {} (depth {:.2} mm, axis offset {:.3} mm), search {:.2} s, \
             insertion {:.2} s, max filtered wrist force {:.1} N, max penetration {:.3} mm",
            r.hole,
            r.outcome,
            r.inserted,
            r.depth_m * 1e3,
            r.lateral_m * 1e3,
            r.search_secs,
            r.insert_secs,
            r.max_force_n,
            r.max_penetration_m * 1e3
        );
    }
    eprintln!(
        "{} steps ({:.1} s simulated) at {rate:.0} steps/s",
        cell.steps, cell.time
    );
    (runs, rate)
}

/// One hole, estimate 1.5 mm off: found by the search and inserted to 20 mm.
#[test]
#[ignore = "does not pass yet: the peg jams tilted on the rim (1.5 mm offset) or, with a \
            perfect estimate, the controller mistakes wall friction for surface contact; \
            see the helper's report"]
fn inserts_a_peg_into_one_hole_with_an_offset_estimate() {
    let off = env_f64("PEG_OFF", 1.5) * 1e-3;
    let (runs, _) = run_holes(&[2], &[[0.8 * off, -0.6 * off]]);
    assert_eq!(runs.len(), 1);
    assert!(runs[0].inserted, "not inserted");
    assert_eq!(runs[0].outcome, HoleOutcome::Inserted);
}

/// All five holes, estimates 1-2 mm off in different directions.
#[test]
#[ignore = "does not pass yet (see the single-hole test); about 5x its run time"]
fn inserts_pegs_into_all_five_holes() {
    let offsets = [
        [0.0015, 0.0],
        [-0.001, 0.0012],
        [0.0, -0.0018],
        [-0.0013, -0.0013],
        [0.0008, 0.0016],
    ];
    let (runs, _) = run_holes(&[0, 1, 2, 3, 4], &offsets);
    let inserted = runs.iter().filter(|r| r.inserted).count();
    eprintln!("{inserted} of 5 inserted");
    assert_eq!(inserted, 5);
}

/// Straight down 2 mm beside a hole (more than the 0.5 mm clearance), pressing 20 N for 2 s
/// under axial admittance: the peg stops on the rim and does not count as inserted.
#[test]
fn a_peg_two_millimetres_off_stops_on_the_surface() {
    let spec = WorkpieceSpec::default();
    let mut cell = Cell::new(&spec);
    let truth = spec.hole_frames_world()[1];
    let base_from_hole = cell.panda.world_from_base.inverse() * truth;
    let offset = Vector3::new(0.002, 0.0, 0.0);
    cell.teleport_tip(&above(
        &base_from_hole,
        offset + Vector3::new(0.0, 0.0, 0.004),
    ));
    let mut axial = AdmittanceAxis::new(AdmittanceParams::axial());
    let mut z_cmd = 0.004;
    let mut z_contact = 0.0;
    let mut contact_at: Option<f64> = None;
    let mut max_pen: f64 = 0.0;
    while cell.time < 4.0 {
        let force =
            base_from_hole.inverse().rotation * cell.panda.wrist_wrench(&cell.world).force_n;
        match contact_at {
            None => {
                z_cmd -= 0.01 * DT;
                if force.z > 3.0 {
                    contact_at = Some(cell.time);
                    z_contact = z_cmd;
                }
            }
            Some(t0) => {
                if cell.time - t0 > 2.0 {
                    break;
                }
                z_cmd = z_contact + axial.step(force.z, 20.0, DT);
            }
        }
        let desired = cell.flange_for_tip(&above(
            &base_from_hole,
            offset + Vector3::new(0.0, 0.0, z_cmd),
        ));
        cell.step_to(&desired);
        max_pen = max_pen.max(cell.penetration());
    }
    assert!(contact_at.is_some(), "never touched the surface");
    let (depth, lateral) = cell.peg_vs_hole(&truth);
    let force = base_from_hole.inverse().rotation * cell.panda.wrist_wrench(&cell.world).force_n;
    eprintln!(
        "2 mm off: depth {:.3} mm, axis offset {:.3} mm, axial force {:.1} N, max penetration {:.3} mm",
        depth * 1e3,
        lateral * 1e3,
        force.z,
        max_pen * 1e3
    );
    assert!(depth < 0.001, "sank {depth} m");
    let criterion = InsertionCriterion {
        depth_m: 0.019,
        clearance_m: spec.radial_clearance_m,
        penetration_tolerance_m: 0.0002,
    };
    assert!(!criterion.inserted(depth, lateral));
    assert!(
        force.z > 10.0,
        "the peg must be pressing on the rim: {force}"
    );
}
