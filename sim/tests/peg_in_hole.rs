//! Scripted peg-in-hole on rapier: the Panda multibody, the five-hole plate as a compound of
//! convex pieces, the control crate's differential IK and `PegInHoleController` (approach ->
//! descend -> touch search -> admittance insertion -> retract), with hole estimates 1-2 mm
//! off the truth.
//!
//! Physics that decide it (measured here): dt 1/1000 s, `contact_recycling = false`,
//! contacts against the fixed plate at 300 Hz (a 60 g peg pressed with 10 N sinks 1.2 mm
//! at rapier's 60 Hz, more than the clearance), `length_unit = 0.01` (see `Cell::new`).
//!
//! Debug knobs (env): PEG_TRACE=1 (trace every 25 ms), PEG_OFF / PEG_DIR / PEG_HOLE (the
//! single-hole case: estimate error in mm, its direction in degrees, the hole), PEG_PRESS,
//! PEG_INS (forces, N), PEG_LK / PEG_LD / PEG_LMAX / PEG_AD (admittance), PEG_FREQ,
//! PEG_LU, PEG_ITERS, PEG_MCV, PEG_PRED, PEG_MASS, PEG_SECT (physics and geometry),
//! PEG_SLIDE=1 with PEG_AX / PEG_W (the Lissajous slide search instead of touching).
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
    PegInHoleInput, PegInHoleParams, PegPhase, SearchMode,
};
use roboloop_sim::{Panda, PandaParams, PhysicsSettings, SimWorld, Workpiece, WorkpieceSpec};

const URDF: &str = include_str!("../../assets/robots/panda.urdf");
const DT: f64 = 1.0 / 1000.0;
/// rapier's `IntegrationParameters::length_unit` for the peg-in-hole world, metres.
const PEG_LENGTH_UNIT: f32 = 0.01;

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
            static_contact_hz: 300.0,
            ..PhysicsSettings::default()
        });
        // rapier's lengths are scaled by `length_unit` (default 1 m): it predicts contacts
        // 20 mm out, tolerates 5 mm of slop and pushes penetrations out at up to 3 m/s, all
        // far beyond a 0.5 mm clearance. At 0.01 (a centimetre world) those are 0.2 mm,
        // 0.05 mm and 0.03 m/s; with the default the search chattered and the peg hopped
        // off the plate (measured: 150-220 N contact spikes, 1-3 of 5 holes found).
        world.physics.integration_parameters.length_unit = PEG_LENGTH_UNIT;
        if let Ok(f) = std::env::var("PEG_ITERS") {
            world.physics.integration_parameters.num_solver_iterations =
                f.parse().expect("PEG_ITERS");
        }
        if let Ok(f) = std::env::var("PEG_LU") {
            world.physics.integration_parameters.length_unit = f.parse().expect("PEG_LU");
        }
        if let Ok(f) = std::env::var("PEG_MCV") {
            world
                .physics
                .integration_parameters
                .normalized_max_corrective_velocity = f.parse().expect("PEG_MCV");
        }
        if let Ok(f) = std::env::var("PEG_PRED") {
            world
                .physics
                .integration_parameters
                .normalized_prediction_distance = f.parse().expect("PEG_PRED");
        }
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
            &PandaParams {
                peg_mass_kg: env_f64("PEG_MASS", PandaParams::default().peg_mass_kg),
                ..PandaParams::default()
            },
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
    /// Filtered (20 Hz) wrist force during the insertion phase: peak and mean, N.
    insert_force_peak_n: f64,
    insert_force_mean_n: f64,
}

/// Runs the controller over `holes` (indices into the workpiece's holes) with estimates
/// offset by `offsets_m` (hole frame x, y); returns per-hole results and steps/s.
fn run_holes(holes: &[usize], offsets_m: &[[f64; 2]]) -> (Vec<HoleRun>, f64) {
    let spec = WorkpieceSpec {
        sectors: env_f64("PEG_SECT", WorkpieceSpec::default().sectors as f64) as usize,
        ..WorkpieceSpec::default()
    };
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
        press_force_n: env_f64("PEG_PRESS", 5.0),
        ..PegInHoleParams::default()
    };
    let mut params = params;
    params.lateral.stiffness_npm = env_f64("PEG_LK", params.lateral.stiffness_npm);
    params.lateral.damping_nspm = env_f64("PEG_LD", params.lateral.damping_nspm);
    params.lateral.max_offset_m = env_f64("PEG_LMAX", params.lateral.max_offset_m);
    params.axial.damping_nspm = env_f64("PEG_AD", params.axial.damping_nspm);
    params.insertion_force_n = env_f64("PEG_INS", params.insertion_force_n);
    if std::env::var("PEG_SLIDE").is_ok() {
        params.search_mode = SearchMode::Slide;
    }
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
    let mut insert_filter = LowPassFilter::new(20.0);
    let (mut insert_peak, mut insert_sum, mut insert_n) = (0.0f64, 0.0f64, 0usize);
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
            insert_filter = LowPassFilter::new(20.0);
            (insert_peak, insert_sum, insert_n) = (0.0, 0.0, 0);
        }
        if controller.phase() == PegPhase::Insert {
            let f = insert_filter.update(wrench.force_n.norm(), DT);
            insert_peak = insert_peak.max(f);
            insert_sum += f;
            insert_n += 1;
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
                insert_force_peak_n: insert_peak,
                insert_force_mean_n: insert_sum / insert_n.max(1) as f64,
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
            let flange_tip = truth[hole].inverse()
                * cell.panda.world_from_base
                * cell.panda.flange_pose(&cell.world)
                * cell.panda.flange_from_tip;
            let slip = (tip.translation.vector - flange_tip.translation.vector) * 1e3;
            let tilt = (tip.rotation * Vector3::z())
                .angle(&-Vector3::z())
                .to_degrees();
            let ftilt = (flange_tip.rotation * Vector3::z())
                .angle(&-Vector3::z())
                .to_degrees();
            let q_tip = truth[hole].inverse()
                * cell.panda.world_from_base
                * cell.ik.model.flange_pose(&cell.q_cmd)
                * cell.panda.flange_from_tip;
            let fc = (base_from_world * truth[hole]).inverse().rotation
                * cell.panda.peg_contact_force(&cell.world);
            eprintln!(
                "  peg-vs-flange [{:.2} {:.2} {:.2}] mm tilt peg {tilt:.2} flange {ftilt:.2} deg qcmd-tip [{:.2} {:.2} {:.2}] contactF [{:.1} {:.1} {:.1}]",
                slip.x,
                slip.y,
                slip.z,
                q_tip.translation.x * 1e3,
                q_tip.translation.y * 1e3,
                q_tip.translation.z * 1e3,
                fc.x,
                fc.y,
                fc.z
            );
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
                insert_force_peak_n: 0.0,
                insert_force_mean_n: 0.0,
            });
        }
    }
    for r in &runs {
        eprintln!(
            "hole {}: {:?}, inserted {} (depth {:.2} mm, axis offset {:.3} mm), search {:.2} s, \
             insertion {:.2} s, max filtered wrist force {:.1} N (insertion: peak {:.1} N, \
             mean {:.1} N), max penetration {:.3} mm",
            r.hole,
            r.outcome,
            r.inserted,
            r.depth_m * 1e3,
            r.lateral_m * 1e3,
            r.search_secs,
            r.insert_secs,
            r.max_force_n,
            r.insert_force_peak_n,
            r.insert_force_mean_n,
            r.max_penetration_m * 1e3
        );
    }
    eprintln!(
        "{} steps ({:.1} s simulated) at {rate:.0} steps/s",
        cell.steps, cell.time
    );
    (runs, rate)
}

/// One hole, estimate 1.5 mm off: found by the touch search and inserted to 20 mm, judged
/// against the true hole (depth AND axis within clearance + 0.2 mm).
#[test]
fn inserts_a_peg_into_one_hole_with_an_offset_estimate() {
    let off = env_f64("PEG_OFF", 1.5) * 1e-3;
    let dir = env_f64("PEG_DIR", (-0.6f64).atan2(0.8).to_degrees()).to_radians();
    let hole = env_f64("PEG_HOLE", 2.0) as usize;
    let (runs, _) = run_holes(&[hole], &[[off * dir.cos(), off * dir.sin()]]);
    assert_eq!(runs.len(), 1);
    assert!(runs[0].inserted, "not inserted");
    assert_eq!(runs[0].outcome, HoleOutcome::Inserted);
}

/// All five holes in one run, estimates 1-2 mm off in different directions.
#[test]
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

/// A deterministic uniform in [0, 1) from (seed, index): splitmix64.
fn unit_random(seed: u64, index: u64) -> f64 {
    let mut z = seed
        .wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add(index.wrapping_mul(0xBF58_476D_1CE4_E5B9))
        .wrapping_add(0x94D0_49BB_1331_11EB);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 53) as f64
}

/// Measurement, not a gate: five holes per run over `PEG_SEEDS` (default 4) estimate-error
/// seeds, each hole's estimate off by a uniform 1-2 mm in a uniform direction. Prints the
/// success count, times and forces.
#[test]
#[ignore = "measurement sweep: ~5x the five-hole test per seed"]
fn insertion_over_estimate_error_seeds() {
    let seeds = env_f64("PEG_SEEDS", 4.0) as u64;
    let (mut inserted, mut total) = (0, 0);
    let mut insert_secs = Vec::new();
    for seed in 0..seeds {
        let offsets: Vec<[f64; 2]> = (0..5u64)
            .map(|h| {
                let r = 0.001 + 0.001 * unit_random(seed, 2 * h);
                let a = std::f64::consts::TAU * unit_random(seed, 2 * h + 1);
                [r * a.cos(), r * a.sin()]
            })
            .collect();
        let (runs, rate) = run_holes(&[0, 1, 2, 3, 4], &offsets);
        let ok = runs.iter().filter(|r| r.inserted).count();
        eprintln!("seed {seed}: {ok} of 5 inserted at {rate:.0} steps/s");
        inserted += ok;
        total += 5;
        insert_secs.extend(runs.iter().filter(|r| r.inserted).map(|r| r.insert_secs));
    }
    eprintln!(
        "over {seeds} seeds: {inserted} of {total} inserted, mean insertion {:.2} s",
        insert_secs.iter().sum::<f64>() / insert_secs.len().max(1) as f64
    );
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

/// Probe (diagnostic): the peg 10 mm deep in hole 0, the flange commanded `push` mm off
/// the hole axis in several directions; prints where the peg settles and the wrist force.
#[test]
#[ignore = "diagnostic probe of the bore's effective radius"]
fn probe_bore_radius() {
    let spec = WorkpieceSpec {
        sectors: env_f64("PEG_SECT", WorkpieceSpec::default().sectors as f64) as usize,
        ..WorkpieceSpec::default()
    };
    let truth = spec.hole_frames_world();
    for push_mm in [0.3, 0.6, 1.0, 2.0] {
        for dir_deg in [0.0_f64, 11.25, 22.5, 45.0, 100.0] {
            let mut cell = Cell::new(&spec);
            let base_from_world = cell.panda.world_from_base.inverse();
            let hole = base_from_world * truth[0];
            cell.teleport_tip(&above(&hole, Vector3::new(0.0, 0.0, -0.010)));
            let a = dir_deg.to_radians();
            let off = Vector3::new(a.cos(), a.sin(), 0.0) * push_mm * 1e-3;
            let mut force = Vector3::zeros();
            for k in 0..800 {
                let s = (k as f64 / 300.0).min(1.0);
                let d =
                    cell.flange_for_tip(&above(&hole, Vector3::new(0.0, 0.0, -0.010) + off * s));
                cell.step_to(&d);
                force = cell.panda.wrist_wrench(&cell.world).force_n;
            }
            let (depth, lateral) = cell.peg_vs_hole(&truth[0]);
            println!(
                "push {push_mm} mm at {dir_deg} deg: depth {:.2} mm lateral {:.3} mm force {:.1} N pen {:.3} mm",
                depth * 1e3,
                lateral * 1e3,
                force.norm(),
                cell.penetration() * 1e3
            );
        }
    }
}
