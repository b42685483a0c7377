//! The boundary fits of RENA: per-row medians, a robust polynomial per side and the
//! check that the two sides keep a consistent width (module docs of [`super`]).

use super::*;

/// The median x of each row's points (`None` for rows without any). Sorts `points`.
pub(super) fn row_medians(points: &mut [(u32, f64)], height: u32) -> Vec<Option<f64>> {
    points.sort_unstable_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)));
    let mut rows = vec![None; height as usize];
    let mut i = 0;
    while i < points.len() {
        let y = points[i].0;
        let mut j = i;
        while j < points.len() && points[j].0 == y {
            j += 1;
        }
        if let Some(row) = rows.get_mut(y as usize) {
            *row = Some(points[i + (j - i) / 2].1);
        }
        i = j;
    }
    rows
}

/// A robust polynomial fit `x = poly(y)` through the rows' boundary x.
pub(super) fn fit_side(rows: &[Option<f64>], p: &RenaParams) -> Option<BoundaryFit> {
    let mut ys = Vec::new();
    let mut xs = Vec::new();
    for (y, x) in rows.iter().enumerate() {
        if let Some(x) = x {
            ys.push(y as f64 + 0.5);
            xs.push(*x);
        }
    }
    let min_rows = p.min_boundary_rows.max(3);
    if ys.len() < min_rows {
        return None;
    }
    let y_min = ys.iter().copied().fold(f64::INFINITY, f64::min);
    let y_max = ys.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let y_ref = 0.5 * (y_min + y_max);
    let y_scale = (0.5 * (y_max - y_min)).max(1.0);
    let mut keep = vec![true; ys.len()];
    let mut coefficients = Vec::new();
    for _round in 0..4 {
        let n = keep.iter().filter(|k| **k).count();
        if n < min_rows {
            return None;
        }
        // Fewer rows than the spread of a quadratic needs: lower the degree.
        let degree = p.fit_degree.min(n / 4).min(4);
        coefficients = polyfit(&ys, &xs, &keep, y_ref, y_scale, degree)?;
        let residuals: Vec<f64> = ys
            .iter()
            .zip(&xs)
            .map(|(y, x)| x - eval(&coefficients, (y - y_ref) / y_scale))
            .collect();
        let mut abs: Vec<f64> = residuals
            .iter()
            .zip(&keep)
            .filter(|(_, k)| **k)
            .map(|(r, _)| r.abs())
            .collect();
        abs.sort_by(f64::total_cmp);
        let mad = abs[abs.len() / 2];
        let threshold = p.outlier_px.max(p.outlier_mad * 1.4826 * mad);
        let next: Vec<bool> = residuals.iter().map(|r| r.abs() <= threshold).collect();
        if next == keep {
            break;
        }
        keep = next;
    }
    let n = keep.iter().filter(|k| **k).count();
    if n < min_rows {
        return None;
    }
    let mut sum_sq = 0.0;
    let (mut top, mut bottom) = (f64::INFINITY, f64::NEG_INFINITY);
    for ((y, x), k) in ys.iter().zip(&xs).zip(&keep) {
        if *k {
            let r = x - eval(&coefficients, (y - y_ref) / y_scale);
            sum_sq += r * r;
            top = top.min(*y);
            bottom = bottom.max(*y);
        }
    }
    Some(BoundaryFit {
        coefficients,
        y_ref,
        y_scale,
        y_range: (top, bottom),
        inliers: n,
        outliers: ys.len() - n,
        rms_px: (sum_sq / n as f64).sqrt(),
    })
}

pub(super) fn eval(c: &[f64], t: f64) -> f64 {
    c.iter().rev().fold(0.0, |acc, v| acc * t + v)
}

/// Least squares of `x` against powers of `t = (y - y_ref) / y_scale`.
pub(super) fn polyfit(
    ys: &[f64],
    xs: &[f64],
    keep: &[bool],
    y_ref: f64,
    y_scale: f64,
    degree: usize,
) -> Option<Vec<f64>> {
    let cols = degree + 1;
    let mut ata = DMatrix::<f64>::zeros(cols, cols);
    let mut atb = DVector::<f64>::zeros(cols);
    let mut powers = [0.0; 9];
    for ((y, x), k) in ys.iter().zip(xs).zip(keep) {
        if !*k {
            continue;
        }
        let t = (y - y_ref) / y_scale;
        let mut v = 1.0;
        for power in powers.iter_mut().take(2 * cols - 1) {
            *power = v;
            v *= t;
        }
        for r in 0..cols {
            atb[r] += powers[r] * x;
            for c in 0..cols {
                ata[(r, c)] += powers[r + c];
            }
        }
    }
    let solution = ata.cholesky()?.solve(&atb);
    let out: Vec<f64> = solution.iter().copied().collect();
    out.iter().all(|v| v.is_finite()).then_some(out)
}

/// The median width over the shared rows if it is positive and consistent.
pub(super) fn consistent_width(
    left: &BoundaryFit,
    right: &BoundaryFit,
    tolerance: f64,
) -> Option<f64> {
    let top = left.y_range.0.max(right.y_range.0);
    let bottom = left.y_range.1.min(right.y_range.1);
    if bottom - top < 2.0 {
        return None;
    }
    let samples = 9;
    let mut widths: Vec<f64> = (0..samples)
        .map(|i| {
            let y = top + (bottom - top) * i as f64 / (samples - 1) as f64;
            right.x_at(y) - left.x_at(y)
        })
        .collect();
    widths.sort_by(f64::total_cmp);
    let median = widths[samples / 2];
    let (lo, hi) = (widths[0], widths[samples - 1]);
    (lo > 0.0 && median > 0.0 && (hi - lo) <= tolerance * median).then_some(median)
}
