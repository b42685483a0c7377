//! The arm's stages: control (the peg-in-hole state machine and the IK), plan (the
//! scan's registration), actuate (the joint motors) and evaluate (the force metrics and
//! the task), and how a peg is judged against the true hole.

use super::*;

/// The peg against the true hole `base_from_hole`: (tip depth below the entry plane,
/// largest lateral distance of the peg axis from the hole axis at the tip and at the entry
/// plane), metres.
pub fn peg_vs_hole(panda: &Panda, world: &SimWorld, base_from_hole: &Isometry3<f64>) -> (f64, f64) {
    let hole_from_tip = base_from_hole.inverse() * panda.peg_tip_pose(world);
    let p = hole_from_tip.translation.vector;
    let axis = hole_from_tip.rotation * Vector3::z();
    let lateral_tip = p.xy().norm();
    let lateral_entry = if axis.z.abs() > 1e-6 {
        (p + axis * (-p.z / axis.z)).xy().norm()
    } else {
        f64::INFINITY
    };
    (-p.z, lateral_tip.max(lateral_entry))
}

/// The median of `values` (the mean of the middle two for an even count); NaN-free input.
fn median(values: &mut [f64]) -> f64 {
    values.sort_by(f64::total_cmp);
    let n = values.len();
    match n {
        0 => f64::INFINITY,
        _ if n % 2 == 1 => values[n / 2],
        _ => 0.5 * (values[n / 2 - 1] + values[n / 2]),
    }
}

/// Control at step `n`: the state machine from the measured flange pose and wrist force,
/// the IK to its desired flange pose. At the end of each insertion the peg is judged
/// against the true hole.
pub(super) fn control(
    m: &ArmModel,
    st: &mut ArmState,
    world: &SimWorld,
    n: u64,
    dt_secs: f64,
) -> Result<(), String> {
    let t = n as f64 * dt_secs;
    if st.status != TaskStatus::Running {
        st.qd_cmd = [0.0; ARM_DOF];
        return Ok(());
    }
    if let (Some(plan), Some(scan)) = (&m.scan, st.scan.as_mut()) {
        if !scan.done() {
            let measured = st.panda.flange_pose(world);
            if let Some(desired) = scan.desired(plan, &measured, t) {
                let seed = JointVector::from(st.q_cmd);
                let sol = m.ik.solve(&desired, &seed);
                if sol.q.iter().all(|v| v.is_finite()) {
                    st.qd_cmd = ((sol.q - seed) / dt_secs.max(1e-9)).into();
                    st.q_cmd = sol.q.into();
                }
            } else {
                st.qd_cmd = [0.0; ARM_DOF];
            }
            return Ok(());
        }
        if scan.result.done_secs.is_none() {
            // The estimates are final: the insertion starts from here.
            scan.result.done_secs = Some(t);
            st.estimates.clone_from(&scan.estimates);
            st.metrics.estimate_errors_m = if scan.result.refined_errors_m.is_empty() {
                scan.result.coarse_errors_m.clone()
            } else {
                scan.result.refined_errors_m.clone()
            };
            st.controller = PegInHoleController::new(m.peg_in_hole.clone(), st.estimates.clone());
        }
    }
    if let Some(period) = m.external_period {
        return external_control(m, st, world, n, period, dt_secs);
    }
    let wrench = st.panda.wrist_wrench(world);
    let input = PegInHoleInput {
        time_secs: t,
        base_from_flange: st.panda.flange_pose(world),
        wrist_force_n: wrench.force_n,
    };
    let hole = st.controller.current_hole();
    let desired = st.controller.step(&input, dt_secs);
    let phase = st.controller.phase();
    if st.phase != PegPhase::Insert && phase == PegPhase::Insert {
        st.metrics.insertion_start_secs = t;
        st.metrics.insertion_force = (0.0, 0.0, 0);
        st.metrics.insertion_offsets_m.clear();
    }
    if st.phase == PegPhase::Insert && phase == PegPhase::Retract {
        let (depth, now) = st
            .truth
            .get(hole)
            .map_or((0.0, f64::INFINITY), |h| peg_vs_hole(&st.panda, world, h));
        let window = &mut st.metrics.insertion_offsets_m;
        if window.is_empty() {
            window.push_back(now);
        }
        let peak_offset = window.iter().copied().fold(0.0, f64::max);
        let lateral = median(window.make_contiguous());
        let (peak, sum, count) = st.metrics.insertion_force;
        st.metrics.holes.push(HoleResult {
            hole,
            // Replaced by the controller's report once the retract ends.
            outcome: HoleOutcome::Inserted,
            inserted: m.criterion.inserted(depth, lateral),
            depth_m: depth,
            axis_offset_m: lateral,
            axis_offset_peak_m: peak_offset,
            search_secs: 0.0,
            insertion_secs: t - st.metrics.insertion_start_secs,
            insertion_force_peak_n: peak,
            insertion_force_mean_n: sum / count.max(1) as f64,
        });
    }
    // Reports of holes just finished: the outcome and search time, and a result for holes
    // that never reached the insertion.
    for report in st.controller.reports() {
        match st.metrics.holes.iter_mut().find(|r| r.hole == report.hole) {
            Some(r) => {
                r.outcome = report.outcome;
                r.search_secs = report.search_time_secs;
            }
            None => st.metrics.holes.push(HoleResult {
                hole: report.hole,
                outcome: report.outcome,
                inserted: false,
                depth_m: 0.0,
                axis_offset_m: f64::INFINITY,
                axis_offset_peak_m: f64::INFINITY,
                search_secs: report.search_time_secs,
                insertion_secs: 0.0,
                insertion_force_peak_n: 0.0,
                insertion_force_mean_n: 0.0,
            }),
        }
    }
    st.phase = phase;
    if phase == PegPhase::Done {
        st.qd_cmd = [0.0; ARM_DOF];
        if st.metrics.done_secs.is_none() {
            st.metrics.done_secs = Some(t);
        }
        return Ok(());
    }
    match &m.ik.params.method {
        IkMethod::DampedLeastSquares => follow(m, st, &desired, dt_secs),
        IkMethod::Clik(gains) => {
            let tool = &m.peg_in_hole.flange_from_tip;
            let p_r = (desired * tool).translation.vector;
            let velocity = st
                .clik_previous_target_m
                .map_or_else(Vector3::zeros, |prev| (p_r - prev) / dt_secs.max(1e-9));
            st.clik_previous_target_m = Some(p_r);
            let q_r = JointVector::from(st.q_cmd);
            let (q, rate) =
                m.ik.clik_step(gains, &q_r, &desired, tool, &velocity, dt_secs);
            if q.iter().all(|v| v.is_finite()) {
                st.q_cmd = q.into();
                st.qd_cmd = rate.into();
            }
        }
    }
    Ok(())
}

/// The joint targets that bring the flange to `desired` (base frame), by the IK solved to
/// convergence (the scan and the `External` controller always use it: they track the full
/// pose, the camera's rotation about its axis included).
fn follow(m: &ArmModel, st: &mut ArmState, desired: &Isometry3<f64>, dt_secs: f64) {
    let seed = JointVector::from(st.q_cmd);
    let sol = m.ik.solve(desired, &seed);
    if sol.q.iter().all(|v| v.is_finite()) {
        st.qd_cmd = ((sol.q - seed) / dt_secs.max(1e-9)).into();
        st.q_cmd = sol.q.into();
    }
}

/// Controller `External`: every `period` steps the caller's flange twist (base frame)
/// moves the flange target by one period's worth; every step the target, offset by the
/// admittance's response to the wrist force (compliance, as the peg-in-hole controller's
/// lateral axes), is what the IK follows.
fn external_control(
    m: &ArmModel,
    st: &mut ArmState,
    world: &SimWorld,
    n: u64,
    period: u64,
    dt_secs: f64,
) -> Result<(), String> {
    let mut target = match st.external_target {
        Some(target) => target,
        None => st.panda.flange_pose(world),
    };
    if n.is_multiple_of(period) {
        let Some(Command::ArmTwist {
            linear_mps,
            angular_radps,
        }) = st.external.take()
        else {
            return Err(no_command(&m.name, n as f64 * dt_secs));
        };
        let h = period as f64 * dt_secs;
        target.translation.vector += Vector3::from(linear_mps) * h;
        target.rotation =
            nalgebra::UnitQuaternion::from_scaled_axis(Vector3::from(angular_radps) * h)
                * target.rotation;
    }
    st.external_target = Some(target);
    let force = st.panda.wrist_wrench(world).force_n;
    let offset = Vector3::from_fn(|k, _| st.external_admittance[k].step(force[k], 0.0, dt_secs));
    let mut desired = target;
    desired.translation.vector += offset;
    follow(m, st, &desired, dt_secs);
    Ok(())
}

/// Plan: the scan's registration, once every view is in. A registration that fails ends
/// the task with the reason.
pub(super) fn plan(m: &ArmModel, st: &mut ArmState, t_secs: f64) {
    let (Some(plan), Some(scan)) = (&m.scan, st.scan.as_mut()) else {
        return;
    };
    if scan.task != scan::ScanTask::Register || st.status != TaskStatus::Running {
        return;
    }
    if let Err(e) = scan::register(plan, scan, &st.truth) {
        st.status = TaskStatus::Failed(format!("{e} (t={t_secs:.3} s)"));
    }
}

/// Actuate every physics step: the joint motors' targets.
pub(super) fn actuate(st: &mut ArmState, world: &mut SimWorld) {
    st.panda.set_joint_targets(world, &st.q_cmd, &st.qd_cmd);
}

/// Evaluate after the physics step: the force metrics and the task (all holes inserted:
/// success when the controller is done; failure on a missed hole or the time limit).
pub(super) fn evaluate(m: &ArmModel, st: &mut ArmState, world: &SimWorld, step: u64, dt_secs: f64) {
    let t = step as f64 * dt_secs;
    let force = st.panda.wrist_wrench(world).force_n.norm();
    let f = st.force_filter.update(force, dt_secs);
    let metrics = &mut st.metrics;
    if matches!(st.phase, PegPhase::Search | PegPhase::Insert) {
        metrics.contact_force_peak_n = metrics.contact_force_peak_n.max(f);
    }
    if st.phase == PegPhase::Insert {
        let (peak, sum, count) = metrics.insertion_force;
        metrics.insertion_force = (peak.max(f), sum + f, count + 1);
        if let Some(h) = st.truth.get(st.controller.current_hole()) {
            let (_, offset) = peg_vs_hole(&st.panda, world, h);
            let window = &mut metrics.insertion_offsets_m;
            window.push_back(offset);
            while window.len() > m.judge_window_steps.max(1) {
                window.pop_front();
            }
        }
    }
    if st.status != TaskStatus::Running {
        return;
    }
    if m.external_period.is_some() {
        return evaluate_external(m, st, world, step, t);
    }
    let n = st.truth.len();
    if metrics.done_secs.is_some() {
        let inserted = metrics.holes.iter().filter(|r| r.inserted).count();
        st.status = if inserted == n {
            TaskStatus::Succeeded(t)
        } else {
            TaskStatus::Failed(format!("inserted {inserted} of {n} pegs"))
        };
    } else if step >= m.time_limit_steps {
        let inserted = metrics.holes.iter().filter(|r| r.inserted).count();
        st.status = TaskStatus::Failed(format!(
            "inserted {inserted} of {n} pegs within {t:.3} s (hole {} unfinished)",
            st.controller.current_hole()
        ));
    }
}

/// The task under controller `External`: success once the peg is inserted in any hole
/// (judged against the true hole like the controller's insertions), failure at the time
/// limit.
fn evaluate_external(m: &ArmModel, st: &mut ArmState, world: &SimWorld, step: u64, t: f64) {
    let scanning = st.scan.as_ref().is_some_and(|s| !s.done());
    if !scanning {
        for (hole, h) in st.truth.iter().enumerate() {
            let (depth, lateral) = peg_vs_hole(&st.panda, world, h);
            if m.criterion.inserted(depth, lateral) {
                st.metrics.holes.push(HoleResult {
                    hole,
                    outcome: HoleOutcome::Inserted,
                    inserted: true,
                    depth_m: depth,
                    axis_offset_m: lateral,
                    axis_offset_peak_m: lateral,
                    search_secs: 0.0,
                    insertion_secs: 0.0,
                    insertion_force_peak_n: st.metrics.contact_force_peak_n,
                    insertion_force_mean_n: 0.0,
                });
                st.metrics.done_secs = Some(t);
                st.status = TaskStatus::Succeeded(t);
                return;
            }
        }
    }
    if step >= m.time_limit_steps {
        st.status = TaskStatus::Failed(format!("no peg inserted within {t:.3} s"));
    }
}
