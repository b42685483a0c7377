//! Tests of the parent module.

use super::*;

fn controller() -> PegInHoleController {
    let hole = HoleEstimate {
        position_m: Vector3::new(0.5, 0.0, 0.1),
        normal: Unit::new_normalize(Vector3::z()),
    };
    PegInHoleController::new(PegInHoleParams::default(), vec![hole])
}

/// Perfect tracking with `force_at(tip_z)` until `phase` is left or `max_ticks` pass.
fn run_until_not(
    c: &mut PegInHoleController,
    phase: PegPhase,
    flange: &mut Isometry3<f64>,
    t: &mut f64,
    force_at: impl Fn(f64) -> f64,
) {
    let dt = 1e-3;
    let base_from_hole = c.holes[0].frame();
    for _ in 0..20_000 {
        let tip = (base_from_hole.inverse() * *flange * c.params.flange_from_tip)
            .translation
            .vector;
        let input = PegInHoleInput {
            time_secs: *t,
            base_from_flange: *flange,
            wrist_force_n: base_from_hole.rotation * Vector3::new(0.0, 0.0, force_at(tip.z)),
        };
        *flange = c.step(&input, dt);
        *t += dt;
        if c.phase() != phase {
            return;
        }
    }
}

#[test]
fn a_force_felt_below_the_estimated_surface_means_the_peg_is_in() {
    // Wall friction from 3 mm below the surface on: not the surface.
    let c = descend_onto(|z| if z < -0.003 { 5.0 } else { 0.0 });
    assert_eq!(c.phase(), PegPhase::Insert);
}

#[test]
fn contact_at_the_surface_starts_the_search() {
    let c = descend_onto(|z| if z < 0.0 { 5.0 } else { 0.0 });
    assert_eq!(c.phase(), PegPhase::Search);
}

/// A controller descending onto `force_at` (tip height in the hole frame -> axial force),
/// run until it leaves the descent.
fn descend_onto(force_at: impl Fn(f64) -> f64 + Copy) -> PegInHoleController {
    descend_onto_from(force_at).0
}

/// [`descend_onto`], with the flange pose and time where the descent ended.
fn descend_onto_from(
    force_at: impl Fn(f64) -> f64 + Copy,
) -> (PegInHoleController, Isometry3<f64>, f64) {
    let mut c = controller();
    let base_from_hole = c.holes[0].frame();
    let start = base_from_hole
        * Isometry3::from_parts(
            Translation3::new(0.0, 0.0, 0.01),
            PegInHoleController::hole_from_tip_rotation(),
        )
        * c.params.flange_from_tip.inverse();
    let (mut flange, mut t) = (start, 0.0);
    run_until_not(&mut c, PegPhase::Approach, &mut flange, &mut t, |_| 0.0);
    run_until_not(&mut c, PegPhase::Descend, &mut flange, &mut t, force_at);
    (c, flange, t)
}

#[test]
fn a_contact_in_the_mouth_of_the_hole_inserts_instead_of_searching() {
    // Caught 0.9 mm down (past the 0.5 mm chamfer): the mouth, not the surface.
    let c = descend_onto(|z| if z < -0.0009 { 5.0 } else { 0.0 });
    assert_eq!(c.phase(), PegPhase::Insert);
    // 0.4 mm down: within the estimate's error of the surface, so search.
    let c = descend_onto(|z| if z < -0.0004 { 5.0 } else { 0.0 });
    assert_eq!(c.phase(), PegPhase::Search);
}

#[test]
fn an_unresisted_press_keeps_pressing_until_the_peg_drops() {
    // The surface at z = 0 is felt on the first touch; then the peg is over the hole and
    // nothing resists: it sinks at the axial admittance's rate, which takes longer than
    // `touch_press_secs` (0.15 s) to cover the 1 mm drop, so a press that ended on time
    // alone would lift it out of the hole it had found (the old behaviour fails here).
    let (mut c, mut flange, mut t) = descend_onto_from(|z| if z < 0.0 { 5.0 } else { 0.0 });
    assert_eq!(c.phase(), PegPhase::Search);
    // From here nothing resists: the peg is over the hole and sinks as fast as the
    // admittance lets it.
    run_until_not(&mut c, PegPhase::Search, &mut flange, &mut t, |_| 0.0);
    assert_eq!(
        c.phase(),
        PegPhase::Insert,
        "the unresisted press must find the hole"
    );
    assert_eq!(
        c.touch_index, 0,
        "found on the first touch, not after lifting out"
    );
}

#[test]
fn touch_points_start_at_the_estimate_and_cover_the_disc() {
    let c = controller();
    let s = c.params.touch_spacing_m;
    assert_eq!(c.touch_point(0), Vector2::zeros());
    let n = ((c.params.touch_radius_m / s).powi(2) * std::f64::consts::PI).ceil() as usize;
    let points: Vec<_> = (0..n).map(|k| c.touch_point(k)).collect();
    // Every spot of the inner disc (radius - spacing) is within 0.75 s of a point.
    let r_in = c.params.touch_radius_m - s;
    let mut worst: f64 = 0.0;
    for i in -20..=20 {
        for j in -20..=20 {
            let q = Vector2::new(i as f64, j as f64) * (r_in / 20.0);
            if q.norm() > r_in {
                continue;
            }
            let d = points
                .iter()
                .map(|p| (p - q).norm())
                .fold(f64::INFINITY, f64::min);
            worst = worst.max(d);
        }
    }
    assert!(worst < 0.75 * s, "gap {worst} m for spacing {s} m");
    assert!(points.iter().all(|p| p.norm() <= c.params.touch_radius_m));
}
