//! What an arm run reports: its metrics (`report.json`) and its trace columns.

use super::*;

fn mean(values: impl Iterator<Item = f64>) -> Option<f64> {
    let (sum, count) = values.fold((0.0, 0usize), |(s, c), v| (s + v, c + 1));
    (count > 0).then(|| sum / count as f64)
}

/// The report metrics of one arm.
pub fn metrics(st: &ArmState) -> std::collections::BTreeMap<String, f64> {
    let m = &st.metrics;
    let mut out = std::collections::BTreeMap::new();
    let inserted: Vec<&HoleResult> = m.holes.iter().filter(|r| r.inserted).collect();
    let holes = st.truth.len().max(1) as f64;
    out.insert("holes_inserted".into(), inserted.len() as f64);
    out.insert("holes_attempted".into(), m.holes.len() as f64);
    out.insert("success_rate".into(), inserted.len() as f64 / holes);
    if let Some(v) = mean(inserted.iter().map(|r| r.search_secs)) {
        out.insert("search_time_mean_secs".into(), v);
    }
    if let Some(v) = mean(inserted.iter().map(|r| r.insertion_secs)) {
        out.insert("insertion_time_mean_secs".into(), v);
    }
    out.insert("contact_force_peak_n".into(), m.contact_force_peak_n);
    if let Some(v) = inserted
        .iter()
        .map(|r| r.insertion_force_peak_n)
        .reduce(f64::max)
    {
        out.insert("insertion_force_peak_n".into(), v);
    }
    if let Some(v) = mean(inserted.iter().map(|r| r.insertion_force_mean_n)) {
        out.insert("insertion_force_mean_n".into(), v);
    }
    if let Some(v) = inserted.iter().map(|r| r.axis_offset_m).reduce(f64::max) {
        out.insert("axis_offset_max_mm".into(), v * 1e3);
    }
    if let Some(v) = mean(m.estimate_errors_m.iter().copied()) {
        out.insert("hole_estimate_error_mm_mean".into(), v * 1e3);
    }
    if let Some(t) = m.done_secs {
        out.insert("task_time_secs".into(), t);
    }
    for r in &m.holes {
        out.insert(format!("hole{}_search_secs", r.hole), r.search_secs);
        out.insert(
            format!("hole{}_inserted", r.hole),
            f64::from(u8::from(r.inserted)),
        );
        out.insert(format!("hole{}_depth_mm", r.hole), r.depth_m * 1e3);
        if r.axis_offset_m.is_finite() {
            out.insert(
                format!("hole{}_axis_offset_mm", r.hole),
                r.axis_offset_m * 1e3,
            );
        }
        if r.axis_offset_peak_m.is_finite() {
            out.insert(
                format!("hole{}_axis_offset_peak_mm", r.hole),
                r.axis_offset_peak_m * 1e3,
            );
        }
    }
    if let Some(scan) = &st.scan {
        scan_metrics(&scan.result, &mut out);
    }
    out.insert(
        "reached_goal".into(),
        f64::from(u8::from(matches!(st.status, TaskStatus::Succeeded(_)))),
    );
    out
}

/// The scan's metrics: estimate errors per hole before and after refinement (mm), the
/// registration's score, runner-up score and RMSE, the fused cloud's size, the rims found,
/// the scan's duration and the mask IoU (with a model).
fn scan_metrics(r: &scan::ScanResult, out: &mut std::collections::BTreeMap<String, f64>) {
    let mut errors = |name: &str, values: &[f64]| {
        for (i, e) in values.iter().enumerate() {
            out.insert(format!("hole{i}_{name}_error_mm"), e * 1e3);
        }
        if let Some(v) = mean(values.iter().copied()) {
            out.insert(format!("{name}_estimate_error_mm_mean"), v * 1e3);
        }
        if let Some(v) = values.iter().copied().reduce(f64::max) {
            out.insert(format!("{name}_estimate_error_mm_max"), v * 1e3);
        }
    };
    errors("coarse", &r.coarse_errors_m);
    errors("refined", &r.refined_errors_m);
    for (name, values) in [
        ("coarse", &r.coarse_height_errors_m),
        ("refined", &r.refined_height_errors_m),
    ] {
        if let Some(v) = values.iter().copied().reduce(f64::max) {
            out.insert(format!("{name}_height_error_mm_max"), v * 1e3);
        }
    }
    if !r.coarse_errors_m.is_empty() {
        out.insert("registration_score".into(), r.score);
        out.insert("registration_runner_up_score".into(), r.runner_up_score);
        out.insert("registration_rmse_mm".into(), r.rmse_m * 1e3);
        out.insert("scan_cloud_points".into(), r.cloud_points as f64);
        out.insert("rims_found".into(), r.rims_found as f64);
        out.insert("consensus_replaced".into(), r.consensus_replaced as f64);
        out.insert(
            "registration_points_in_holes".into(),
            r.points_in_holes as f64,
        );
        out.insert(
            "registration_runner_up_points_in_holes".into(),
            r.runner_up_points_in_holes as f64,
        );
        out.insert("registration_slide_mm".into(), r.slide_m * 1e3);
        out.insert(
            "registration_points_in_holes_before_slide".into(),
            r.points_in_holes_before_slide as f64,
        );
        if let Some(v) = r.axis_errors_rad.iter().copied().reduce(f64::max) {
            out.insert("hole_axis_error_deg_max".into(), v.to_degrees());
        }
    }
    if let Some(t) = r.done_secs {
        out.insert("scan_time_secs".into(), t);
    }
    if r.mask_frames > 0 {
        out.insert("mask_iou".into(), r.mask_iou_sum / r.mask_frames as f64);
    }
}

/// Trace columns of one arm.
pub const TRACE_COLUMNS: [&str; 12] = [
    "tip_x_m",
    "tip_y_m",
    "tip_z_m",
    "phase",
    "hole",
    "force_x_n",
    "force_y_n",
    "force_z_n",
    "force_filtered_n",
    "tip_depth_m",
    "tip_lateral_m",
    "holes_inserted",
];

/// The phase as a number for the trace: 0 approach, 1 descend, 2 search, 3 insert,
/// 4 retract, 5 done (6: the scan, see [`trace_values`]).
fn phase_code(p: PegPhase) -> f64 {
    match p {
        PegPhase::Approach => 0.0,
        PegPhase::Descend => 1.0,
        PegPhase::Search => 2.0,
        PegPhase::Insert => 3.0,
        PegPhase::Retract => 4.0,
        PegPhase::Done => 5.0,
    }
}

/// The trace values of one arm, in [`TRACE_COLUMNS`] order: the peg tip in the world, the
/// wrist force in the base frame, the tip against the current true hole.
pub fn trace_values(st: &ArmState, world: &SimWorld) -> [f64; 12] {
    let tip = st.panda.peg_tip_pose_world(world).translation.vector;
    let f = st.panda.wrist_wrench(world).force_n;
    let hole = st.controller.current_hole();
    let (depth, lateral) = st
        .truth
        .get(hole.min(st.truth.len().saturating_sub(1)))
        .map_or((f64::NAN, f64::NAN), |h| peg_vs_hole(&st.panda, world, h));
    [
        tip.x,
        tip.y,
        tip.z,
        if st.scan.as_ref().is_some_and(|s| !s.done()) {
            6.0
        } else {
            phase_code(st.phase)
        },
        hole as f64,
        f.x,
        f.y,
        f.z,
        st.force_filter.value.unwrap_or(0.0),
        depth,
        lateral,
        st.metrics.holes.iter().filter(|r| r.inserted).count() as f64,
    ]
}
