//! The boundary F1 score (BFScore, Csurka et al., BMVC 2013): how well a predicted mask's
//! outline matches the truth's, which IoU barely sees (a mask one pixel too fat along a
//! long boundary loses little IoU and much of its boundary precision).
//!
//! A boundary pixel is a positive pixel with a 4-neighbour (inside the image) that is
//! negative. Precision is the share of the predicted boundary's pixels that lie within
//! `tolerance_px` (Euclidean) of a true boundary pixel, recall the share of the true
//! boundary's pixels within that distance of a predicted one, and the score their harmonic
//! mean. Two masks without a boundary score 1; a boundary on one side only scores 0. The
//! usual tolerance (MATLAB's `bfscore`) is 0.75 % of the image diagonal:
//! [`default_tolerance_px`].

use crate::error::{PerceptionError, Result};
use crate::mask::Mask;

/// 0.75 % of the image diagonal, pixels (1.5 px at 160 x 120).
pub fn default_tolerance_px(width: u32, height: u32) -> f64 {
    0.0075 * f64::from(width).hypot(f64::from(height))
}

/// The boundary pixels of `m`, as a mask.
fn boundary(m: &Mask) -> Vec<bool> {
    let (w, h) = (m.width as usize, m.height as usize);
    let at = |x: usize, y: usize| m.data[y * w + x] != 0;
    let mut out = vec![false; w * h];
    for y in 0..h {
        for x in 0..w {
            if !at(x, y) {
                continue;
            }
            let negative_neighbour = (x > 0 && !at(x - 1, y))
                || (x + 1 < w && !at(x + 1, y))
                || (y > 0 && !at(x, y - 1))
                || (y + 1 < h && !at(x, y + 1));
            out[y * w + x] = negative_neighbour;
        }
    }
    out
}

/// Of the pixels set in `from`, how many lie within `tolerance_px` of one set in `to`;
/// and how many `from` holds.
fn matched(from: &[bool], to: &[bool], w: usize, h: usize, tolerance_px: f64) -> (usize, usize) {
    let r = tolerance_px.floor() as isize;
    let r2 = tolerance_px * tolerance_px;
    let mut hit = 0;
    let mut total = 0;
    for y in 0..h as isize {
        for x in 0..w as isize {
            if !from[y as usize * w + x as usize] {
                continue;
            }
            total += 1;
            let near = (-r..=r).any(|dy| {
                (-r..=r).any(|dx| {
                    let (u, v) = (x + dx, y + dy);
                    (dx * dx + dy * dy) as f64 <= r2
                        && u >= 0
                        && v >= 0
                        && (u as usize) < w
                        && (v as usize) < h
                        && to[v as usize * w + u as usize]
                })
            });
            hit += usize::from(near);
        }
    }
    (hit, total)
}

/// The BFScore of `predicted` against `truth` (same size) at `tolerance_px`.
pub fn bf_score(predicted: &Mask, truth: &Mask, tolerance_px: f64) -> Result<f64> {
    predicted.check_size()?;
    truth.check_size()?;
    if (predicted.width, predicted.height) != (truth.width, truth.height) {
        return Err(PerceptionError::SizeMismatch {
            what: "predicted vs true mask".into(),
            left_width: predicted.width,
            left_height: predicted.height,
            right_width: truth.width,
            right_height: truth.height,
        });
    }
    if !(tolerance_px.is_finite() && tolerance_px >= 0.0) {
        return Err(PerceptionError::InvalidParameter(format!(
            "BFScore tolerance {tolerance_px} px must be finite and not negative"
        )));
    }
    let (w, h) = (truth.width as usize, truth.height as usize);
    let (bp, bt) = (boundary(predicted), boundary(truth));
    let (p_hit, p_total) = matched(&bp, &bt, w, h, tolerance_px);
    let (t_hit, t_total) = matched(&bt, &bp, w, h, tolerance_px);
    Ok(match (p_total, t_total) {
        (0, 0) => 1.0,
        (0, _) | (_, 0) => 0.0,
        _ => {
            let precision = p_hit as f64 / p_total as f64;
            let recall = t_hit as f64 / t_total as f64;
            if precision + recall == 0.0 {
                0.0
            } else {
                2.0 * precision * recall / (precision + recall)
            }
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A `w x h` mask whose pixels with `x < edge` are positive.
    fn half(w: u32, h: u32, edge: u32) -> Mask {
        let data = (0..w * h).map(|i| u8::from(i % w < edge)).collect();
        Mask::from_data(w, h, data).expect("sized")
    }

    #[test]
    fn identical_masks_score_one_and_empty_ones_too() {
        let m = half(40, 30, 17);
        assert_eq!(bf_score(&m, &m, 1.5).expect("scores"), 1.0);
        let empty = Mask::new(40, 30);
        assert_eq!(bf_score(&empty, &empty, 1.5).expect("scores"), 1.0);
        assert_eq!(bf_score(&m, &empty, 1.5).expect("scores"), 0.0);
    }

    #[test]
    fn a_shifted_boundary_counts_within_the_tolerance_only() {
        let truth = half(40, 30, 17);
        // One pixel off: within 1.5 px.
        assert_eq!(
            bf_score(&half(40, 30, 18), &truth, 1.5).expect("scores"),
            1.0
        );
        // Three pixels off: beyond it, though IoU is still 17/20.
        assert_eq!(
            bf_score(&half(40, 30, 20), &truth, 1.5).expect("scores"),
            0.0
        );
        assert_eq!(
            bf_score(&half(40, 30, 20), &truth, 3.0).expect("scores"),
            1.0
        );
    }

    #[test]
    fn a_spurious_blob_costs_precision_not_recall() {
        let truth = half(40, 30, 17);
        let mut predicted = truth.clone();
        // A 3 x 3 positive blob far inside the negative side: 8 boundary pixels that
        // match nothing, against the 30 that match.
        for y in 10..13 {
            for x in 30..33 {
                predicted.data[y * 40 + x] = 1;
            }
        }
        let p = 30.0 / 38.0;
        let expected = 2.0 * p / (p + 1.0);
        let got = bf_score(&predicted, &truth, 1.5).expect("scores");
        assert!((got - expected).abs() < 1e-12, "{got} vs {expected}");
    }
}
