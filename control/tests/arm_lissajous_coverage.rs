//! Protects the Lissajous search (`peg-in-hole-segmentation.txt`, Eq. 6, Table 3): how close
//! the pattern passes to every point of the search disc, i.e. the largest hole-estimate error
//! a search can recover for a given capture radius (clearance plus chamfer).
//!
//! Measured facts it pins: the paper's pattern (no phase) retraces itself and leaves a gap
//! of ~6.5 mm in a 10 mm disc however long it runs; the drifting-phase variant
//! ([`LissajousParams::drifting`]) closes it to under 1 mm within 5 periods (63 s).

use roboloop_control::arm::LissajousParams;

/// Search disc: the paper's mean estimate errors were 5.3 mm (registration only) and 2.3 mm
/// (with the CNN); a 10 mm disc holds both with margin.
const DISC_M: f64 = 0.010;

#[test]
fn paper_pattern_retraces_itself_and_leaves_gaps() {
    let p = LissajousParams::paper();
    let (grid, cap) = (0.0005, 0.008);
    let one = p.coverage_gap_m(DISC_M, p.period_secs(), grid, cap);
    let three = p.coverage_gap_m(DISC_M, 3.0 * p.period_secs(), grid, cap);
    // x(T/2 - t) = x(t), y(T/2 - t) = y(t): each quarter period retraces the previous one.
    let half = p.coverage_gap_m(DISC_M, 0.5 * p.period_secs(), grid, cap);
    println!(
        "paper pattern gap: {:.2} mm after 1/2 period, {:.2} after 1, {:.2} after 3",
        half * 1e3,
        one * 1e3,
        three * 1e3
    );
    assert!(
        (one - three).abs() < 1e-4,
        "more periods add nothing: {one} vs {three}"
    );
    assert!(half >= one);
    assert!(one > 0.005 && one < cap, "gap {one}");
}

#[test]
fn drifting_pattern_covers_the_disc_within_clearance_plus_chamfer() {
    let p = LissajousParams::drifting();
    let (grid, cap) = (0.00025, 0.005);
    let two = p.coverage_gap_m(DISC_M, 2.0 * p.period_secs(), grid, cap);
    let five = p.coverage_gap_m(DISC_M, 5.0 * p.period_secs(), grid, cap);
    println!(
        "drifting pattern gap: {:.2} mm after 2 periods, {:.2} after 5",
        two * 1e3,
        five * 1e3
    );
    // Capture radius of a 0.5 mm clearance with a 0.5 mm chamfer: 1 mm.
    assert!(five < 0.001, "gap after 5 periods {five}");
    assert!(two < 0.0025, "gap after 2 periods {two}");
}
