//! Balanced cross-entropy (irdc-net-mobile-robot.txt, Eq. 1).
//!
//! For each image, `beta = 1 - positives / (H W)`; a positive pixel's cross-entropy is
//! weighted by `beta`, a negative one's by `1 - beta`, so the rarer class counts more.
//! `p` is the softmax probability of class 1 from the two logits. The loss is the mean
//! over all pixels of the batch:
//! `L = -1/N sum [beta y log p + (1 - beta)(1 - y) log(1 - p)]`.
//!
//! [`weighted_balanced_cross_entropy`] scales the negative term by a further factor
//! `w_neg`: with `w_neg > 1` a negative pixel taken for positive (for the floor task, an
//! obstacle taken for free floor, the error a robot drives into) costs more than the
//! reverse. `w_neg = 1` is the seeds' loss, bit for bit.

use super::tensor::Tensor;

/// Loss and gradient w.r.t. the logits `[n, 2, h, w]`, given labels `n * h * w` (0 or 1).
pub fn balanced_cross_entropy(logits: &Tensor, labels: &[u8]) -> (f32, Tensor) {
    weighted_balanced_cross_entropy(logits, labels, 1.0)
}

/// [`balanced_cross_entropy`] with the negative class's weight multiplied by
/// `negative_weight` (see the module docs).
pub fn weighted_balanced_cross_entropy(
    logits: &Tensor,
    labels: &[u8],
    negative_weight: f32,
) -> (f32, Tensor) {
    assert_eq!(logits.c, 2, "two-class logits");
    let plane = logits.plane();
    assert_eq!(labels.len(), logits.n * plane, "label count");
    let total = (logits.n * plane) as f64;
    let mut grad = logits.zeros_like();
    let mut loss = 0.0f64;
    for b in 0..logits.n {
        let lab = &labels[b * plane..(b + 1) * plane];
        let positives = lab.iter().filter(|&&y| y != 0).count();
        let beta = 1.0 - positives as f32 / plane as f32;
        let z = logits.item(b);
        let g = grad.item_mut(b);
        for i in 0..plane {
            let (z0, z1) = (z[i], z[plane + i]);
            // log-softmax, stable.
            let m = z0.max(z1);
            let lse = m + ((z0 - m).exp() + (z1 - m).exp()).ln();
            let (lp0, lp1) = (z0 - lse, z1 - lse);
            let p1 = lp1.exp();
            let (weight, y, lp) = if lab[i] != 0 {
                (beta, 1.0, lp1)
            } else {
                ((1.0 - beta) * negative_weight, 0.0, lp0)
            };
            loss -= f64::from(weight * lp);
            // d/dz1 of -w log p_y = w (p1 - y); d/dz0 = -that.
            let d = weight * (p1 - y) / total as f32;
            g[plane + i] = d;
            g[i] = -d;
        }
    }
    ((loss / total) as f32, grad)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gradient_matches_finite_differences() {
        let z: Vec<f32> = (0..16).map(|i| ((i * 7) % 5) as f32 * 0.4 - 0.8).collect();
        let logits = Tensor::from_vec(2, 2, 2, 2, z);
        let labels = [1, 0, 0, 0, 1, 1, 0, 1];
        let (_, g) = balanced_cross_entropy(&logits, &labels);
        for i in 0..logits.data.len() {
            let mut p = logits.clone();
            p.data[i] += 1e-2;
            let mut m = logits.clone();
            m.data[i] -= 1e-2;
            let fd = (balanced_cross_entropy(&p, &labels).0
                - balanced_cross_entropy(&m, &labels).0)
                / 2e-2;
            assert!((fd - g.data[i]).abs() < 1e-3, "{i}: {fd} vs {}", g.data[i]);
        }
    }

    #[test]
    fn weighted_gradient_matches_finite_differences() {
        let z: Vec<f32> = (0..16).map(|i| ((i * 3) % 7) as f32 * 0.3 - 0.9).collect();
        let logits = Tensor::from_vec(2, 2, 2, 2, z);
        let labels = [0, 0, 1, 0, 1, 1, 0, 1];
        let loss = |t: &Tensor| weighted_balanced_cross_entropy(t, &labels, 2.5);
        let (_, g) = loss(&logits);
        for i in 0..logits.data.len() {
            let mut p = logits.clone();
            p.data[i] += 1e-2;
            let mut m = logits.clone();
            m.data[i] -= 1e-2;
            let fd = (loss(&p).0 - loss(&m).0) / 2e-2;
            assert!((fd - g.data[i]).abs() < 1e-3, "{i}: {fd} vs {}", g.data[i]);
        }
    }

    #[test]
    fn negative_weight_scales_only_the_negative_pixels() {
        // Labels [1, 0, 0, 0]: beta = 0.75 for the positive, 0.25 (times w) for negatives.
        let logits = Tensor::zeros(1, 2, 2, 2);
        let (plain_loss, plain) = balanced_cross_entropy(&logits, &[1, 0, 0, 0]);
        let (loss, g) = weighted_balanced_cross_entropy(&logits, &[1, 0, 0, 0], 3.0);
        let ln2 = std::f32::consts::LN_2;
        assert!((loss - (0.75 * ln2 + 3.0 * 3.0 * 0.25 * ln2) / 4.0).abs() < 1e-6);
        // The positive pixel's gradient is unchanged; each negative one's is tripled.
        assert_eq!(g.data[4], plain.data[4]);
        for i in 5..8 {
            assert!((g.data[i] - 3.0 * plain.data[i]).abs() < 1e-7);
        }
        assert!(loss > plain_loss);
        // Weight 1 is the seeds' loss bit for bit.
        let (one, g1) = weighted_balanced_cross_entropy(&logits, &[1, 0, 0, 0], 1.0);
        assert_eq!((one.to_bits(), g1.data), (plain_loss.to_bits(), plain.data));
    }

    #[test]
    fn rare_class_is_weighted_up() {
        // One positive pixel in four: beta = 0.75 for it, 0.25 for the negatives.
        let logits = Tensor::zeros(1, 2, 2, 2);
        let (loss, g) = balanced_cross_entropy(&logits, &[1, 0, 0, 0]);
        let ln2 = std::f32::consts::LN_2;
        assert!((loss - (0.75 * ln2 + 3.0 * 0.25 * ln2) / 4.0).abs() < 1e-6);
        assert!(g.data[4].abs() > 2.9 * g.data[5].abs());
    }
}
