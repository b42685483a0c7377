//! Balanced cross-entropy (irdc-net-mobile-robot.txt, Eq. 1).
//!
//! For each image, `beta = 1 - positives / (H W)`; a positive pixel's cross-entropy is
//! weighted by `beta`, a negative one's by `1 - beta`, so the rarer class counts more.
//! `p` is the softmax probability of class 1 from the two logits. The loss is the mean
//! over all pixels of the batch:
//! `L = -1/N sum [beta y log p + (1 - beta)(1 - y) log(1 - p)]`.

use super::tensor::Tensor;

/// Loss and gradient w.r.t. the logits `[n, 2, h, w]`, given labels `n * h * w` (0 or 1).
pub fn balanced_cross_entropy(logits: &Tensor, labels: &[u8]) -> (f32, Tensor) {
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
                (1.0 - beta, 0.0, lp0)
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
    fn rare_class_is_weighted_up() {
        // One positive pixel in four: beta = 0.75 for it, 0.25 for the negatives.
        let logits = Tensor::zeros(1, 2, 2, 2);
        let (loss, g) = balanced_cross_entropy(&logits, &[1, 0, 0, 0]);
        let ln2 = std::f32::consts::LN_2;
        assert!((loss - (0.75 * ln2 + 3.0 * 0.25 * ln2) / 4.0).abs() < 1e-6);
        assert!(g.data[4].abs() > 2.9 * g.data[5].abs());
    }
}
