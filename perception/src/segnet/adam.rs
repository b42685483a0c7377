//! The Adam optimiser (Kingma and Ba), as both seeds train with it at lr = 1e-3.
//!
//! `m = b1 m + (1 - b1) g`, `v = b2 v + (1 - b2) g^2`,
//! `theta -= lr m_hat / (sqrt(v_hat) + eps)` with bias-corrected `m_hat`, `v_hat`;
//! b1 = 0.9, b2 = 0.999, eps = 1e-8. Non-trainable entries (running statistics) are skipped.

use super::param::ParamStore;

/// Optimiser state: one first and second moment per trainable scalar.
#[derive(Clone, Debug, PartialEq)]
pub struct Adam {
    /// Learning rate (the seeds use 1e-3).
    pub lr: f32,
    /// First-moment decay, 0.9.
    pub beta1: f32,
    /// Second-moment decay, 0.999.
    pub beta2: f32,
    /// Denominator floor, 1e-8.
    pub eps: f32,
    /// Updates taken so far.
    pub step: u64,
    /// First moments, one vector per parameter (empty for buffers).
    pub m: Vec<Vec<f32>>,
    /// Second moments.
    pub v: Vec<Vec<f32>>,
}

impl Adam {
    /// Zero moments shaped like `ps`.
    pub fn new(ps: &ParamStore, lr: f32) -> Self {
        let zeros = |p: &super::param::Param| {
            if p.trainable {
                vec![0.0; p.data.len()]
            } else {
                Vec::new()
            }
        };
        Self {
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            step: 0,
            m: ps.params.iter().map(zeros).collect(),
            v: ps.params.iter().map(zeros).collect(),
        }
    }

    /// One update from the gradients in `ps`.
    pub fn update(&mut self, ps: &mut ParamStore) {
        self.step += 1;
        let t = self.step as i32;
        let c1 = 1.0 - self.beta1.powi(t);
        let c2 = 1.0 - self.beta2.powi(t);
        for ((p, m), v) in ps.params.iter_mut().zip(&mut self.m).zip(&mut self.v) {
            if !p.trainable {
                continue;
            }
            for (((w, &g), mi), vi) in p.data.iter_mut().zip(&p.grad).zip(m).zip(v) {
                *mi = self.beta1 * *mi + (1.0 - self.beta1) * g;
                *vi = self.beta2 * *vi + (1.0 - self.beta2) * g * g;
                *w -= self.lr * (*mi / c1) / ((*vi / c2).sqrt() + self.eps);
            }
        }
    }
}
