//! 2-D batch normalisation over (batch, row, column) per channel.
//!
//! Training mode normalises with the batch statistics (biased variance) and updates the
//! running mean and (unbiased) variance with momentum 0.1, PyTorch's convention; eval mode
//! uses the running statistics. eps = 1e-5. Sums are taken in f64 in a fixed order, so the
//! statistics do not depend on the thread count.

use super::super::param::{ParamId, ParamStore};
use super::super::tensor::Tensor;

/// Numerical floor added to the variance.
pub const BN_EPS: f32 = 1e-5;
const MOMENTUM: f32 = 0.1;

/// A batch-norm layer: `y = gamma (x - mean) / sqrt(var + eps) + beta`.
#[derive(Clone, Debug)]
pub struct BatchNorm2d {
    /// Channels.
    pub c: usize,
    /// Scale `[c]`, initialised to 1.
    pub gamma: ParamId,
    /// Shift `[c]`, initialised to 0.
    pub beta: ParamId,
    /// Running mean `[c]` (not trainable).
    pub running_mean: ParamId,
    /// Running variance `[c]` (not trainable), initialised to 1.
    pub running_var: ParamId,
    xhat: Tensor,
    inv_std: Vec<f32>,
}

impl BatchNorm2d {
    /// A new layer named `name`.
    pub fn new(ps: &mut ParamStore, name: &str, c: usize) -> Self {
        Self {
            c,
            gamma: ps.add(format!("{name}.gamma"), vec![c], vec![1.0; c]),
            beta: ps.add(format!("{name}.beta"), vec![c], vec![0.0; c]),
            running_mean: ps.add_buffer(format!("{name}.running_mean"), vec![0.0; c]),
            running_var: ps.add_buffer(format!("{name}.running_var"), vec![1.0; c]),
            xhat: Tensor::default(),
            inv_std: Vec::new(),
        }
    }

    /// Per-channel `(scale, shift)` such that eval-mode output is `scale * x + shift`.
    pub fn eval_affine(&self, ps: &ParamStore) -> (Vec<f32>, Vec<f32>) {
        let (g, b) = (ps.data(self.gamma), ps.data(self.beta));
        let (m, v) = (ps.data(self.running_mean), ps.data(self.running_var));
        (0..self.c)
            .map(|i| {
                let s = g[i] / (v[i] + BN_EPS).sqrt();
                (s, b[i] - m[i] * s)
            })
            .unzip()
    }

    /// Forward pass. In training mode, updates the running statistics in `ps` and caches
    /// the normalised input.
    pub fn forward(&mut self, ps: &mut ParamStore, x: &Tensor, train: bool) -> Tensor {
        assert_eq!(x.c, self.c, "batch norm channels");
        let plane = x.plane();
        let mut y = x.clone();
        if !train {
            let (s, t) = self.eval_affine(ps);
            for item in y.data.chunks_mut(x.item_len()) {
                for (c, p) in item.chunks_mut(plane).enumerate() {
                    p.iter_mut().for_each(|v| *v = s[c] * *v + t[c]);
                }
            }
            return y;
        }
        let count = (x.n * plane) as f64;
        let mut mean = vec![0.0f32; self.c];
        let mut inv_std = vec![0.0f32; self.c];
        let mut var_unbiased = vec![0.0f32; self.c];
        for c in 0..self.c {
            let mut s = 0.0f64;
            for b in 0..x.n {
                s += x.item(b)[c * plane..(c + 1) * plane]
                    .iter()
                    .map(|&v| f64::from(v))
                    .sum::<f64>();
            }
            let m = s / count;
            let mut ss = 0.0f64;
            for b in 0..x.n {
                ss += x.item(b)[c * plane..(c + 1) * plane]
                    .iter()
                    .map(|&v| (f64::from(v) - m).powi(2))
                    .sum::<f64>();
            }
            let var = ss / count;
            mean[c] = m as f32;
            inv_std[c] = (1.0 / (var + f64::from(BN_EPS)).sqrt()) as f32;
            var_unbiased[c] = (ss / (count - 1.0).max(1.0)) as f32;
        }
        {
            let rm = &mut ps.get_mut(self.running_mean).data;
            for (r, m) in rm.iter_mut().zip(&mean) {
                *r = (1.0 - MOMENTUM) * *r + MOMENTUM * m;
            }
            let rv = &mut ps.get_mut(self.running_var).data;
            for (r, v) in rv.iter_mut().zip(&var_unbiased) {
                *r = (1.0 - MOMENTUM) * *r + MOMENTUM * v;
            }
        }
        let (g, bt) = (ps.data(self.gamma), ps.data(self.beta));
        let mut xhat = x.clone();
        for (xi, yi) in xhat
            .data
            .chunks_mut(x.item_len())
            .zip(y.data.chunks_mut(x.item_len()))
        {
            for c in 0..self.c {
                let r = c * plane..(c + 1) * plane;
                for (h, o) in xi[r.clone()].iter_mut().zip(&mut yi[r]) {
                    *h = (*h - mean[c]) * inv_std[c];
                    *o = g[c] * *h + bt[c];
                }
            }
        }
        self.xhat = xhat;
        self.inv_std = inv_std;
        y
    }

    /// Backward pass (training-mode statistics): adds gamma/beta gradients, returns dx.
    pub fn backward(&mut self, ps: &mut ParamStore, dy: &Tensor) -> Tensor {
        let plane = dy.plane();
        let count = (dy.n * plane) as f32;
        let mut sum_dy = vec![0.0f32; self.c];
        let mut sum_dy_xhat = vec![0.0f32; self.c];
        for b in 0..dy.n {
            let (d, h) = (dy.item(b), self.xhat.item(b));
            for c in 0..self.c {
                let r = c * plane..(c + 1) * plane;
                for (&dv, &hv) in d[r.clone()].iter().zip(&h[r]) {
                    sum_dy[c] += dv;
                    sum_dy_xhat[c] += dv * hv;
                }
            }
        }
        let gamma = ps.data(self.gamma).to_vec();
        let mut dx = dy.clone();
        for b in 0..dy.n {
            let h = self.xhat.item(b);
            let di = dx.item_mut(b);
            for c in 0..self.c {
                let k = gamma[c] * self.inv_std[c] / count;
                let r = c * plane..(c + 1) * plane;
                for (d, &hv) in di[r.clone()].iter_mut().zip(&h[r]) {
                    *d = k * (count * *d - sum_dy[c] - hv * sum_dy_xhat[c]);
                }
            }
        }
        for (a, b) in ps.get_mut(self.gamma).grad.iter_mut().zip(&sum_dy_xhat) {
            *a += b;
        }
        for (a, b) in ps.get_mut(self.beta).grad.iter_mut().zip(&sum_dy) {
            *a += b;
        }
        dx
    }
}
