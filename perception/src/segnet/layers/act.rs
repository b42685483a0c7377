//! Activations: tanh (Binary-SegNet Eq. 1, in place of ReLU), ReLU6 (IRDC-Net's inverted
//! residuals), ReLU (SegNet's and FCN's VGG blocks) and sign with the straight-through estimator (Eq. 2).
//!
//! tanh is evaluated by [`tanh_fast`], a rational approximation (Eigen's float tanh:
//! `x p(x^2) / q(x^2)` clamped to |x| <= 7.905), a few ulp from the true value and about
//! 10x cheaper than `f32::tanh`; it keeps the engine's per-frame cost in the convolutions.
//! Training and inference use the same function, so they agree.

use super::super::tensor::Tensor;

/// tanh(x) by a rational approximation (see the module docs); odd, monotone, |y| <= 1.
#[inline]
pub fn tanh_fast(x: f32) -> f32 {
    const CLAMP: f32 = 7.905_311;
    const A1: f32 = 4.893_524_6e-3;
    const A3: f32 = 6.372_619_3e-4;
    const A5: f32 = 1.485_722_4e-5;
    const A7: f32 = 5.122_297e-8;
    const A9: f32 = -8.604_672e-11;
    const A11: f32 = 2.000_188e-13;
    const A13: f32 = -2.760_768_5e-16;
    const B0: f32 = 4.893_525e-3;
    const B2: f32 = 2.268_434_6e-3;
    const B4: f32 = 1.185_347e-4;
    const B6: f32 = 1.198_258_4e-6;
    let x = x.clamp(-CLAMP, CLAMP);
    let x2 = x * x;
    let p = x2 * (x2 * (x2 * (x2 * (x2 * (x2 * A13 + A11) + A9) + A7) + A5) + A3) + A1;
    let q = x2 * (x2 * (x2 * B6 + B4) + B2) + B0;
    (x * p / q).clamp(-1.0, 1.0)
}

/// Applies [`tanh_fast`] to every element in place.
pub fn tanh_in_place(v: &mut [f32]) {
    for x in v {
        *x = tanh_fast(*x);
    }
}

/// The tanh layer; caches its output for the backward pass (dy (1 - y^2)).
#[derive(Clone, Debug, Default)]
pub struct Tanh {
    y: Tensor,
}

impl Tanh {
    /// Forward pass.
    pub fn forward(&mut self, mut x: Tensor, train: bool) -> Tensor {
        tanh_in_place(&mut x.data);
        if train {
            self.y = x.clone();
        }
        x
    }

    /// Backward pass.
    pub fn backward(&mut self, mut dy: Tensor) -> Tensor {
        for (d, &y) in dy.data.iter_mut().zip(&self.y.data) {
            *d *= 1.0 - y * y;
        }
        dy
    }
}

/// min(max(x, 0), 6), MobileNetV2's activation; caches its input.
#[derive(Clone, Debug, Default)]
pub struct Relu6 {
    x: Tensor,
}

impl Relu6 {
    /// Forward pass.
    pub fn forward(&mut self, x: Tensor, train: bool) -> Tensor {
        let mut y = x.clone();
        y.data.iter_mut().for_each(|v| *v = v.clamp(0.0, 6.0));
        if train {
            self.x = x;
        }
        y
    }

    /// Backward pass: the gradient passes where 0 < x < 6.
    pub fn backward(&mut self, mut dy: Tensor) -> Tensor {
        for (d, &x) in dy.data.iter_mut().zip(&self.x.data) {
            if x <= 0.0 || x >= 6.0 {
                *d = 0.0;
            }
        }
        dy
    }
}

/// max(x, 0), VGG's activation; caches its input.
#[derive(Clone, Debug, Default)]
pub struct Relu {
    x: Tensor,
}

impl Relu {
    /// Forward pass.
    pub fn forward(&mut self, x: Tensor, train: bool) -> Tensor {
        let mut y = x.clone();
        y.data.iter_mut().for_each(|v| *v = v.max(0.0));
        if train {
            self.x = x;
        }
        y
    }

    /// Backward pass: the gradient passes where x > 0.
    pub fn backward(&mut self, mut dy: Tensor) -> Tensor {
        for (d, &x) in dy.data.iter_mut().zip(&self.x.data) {
            if x <= 0.0 {
                *d = 0.0;
            }
        }
        dy
    }
}

/// sign with the straight-through estimator, as a standalone layer (the binary
/// convolution applies the same rule internally): forward sign(x) (sign(0) = +1), backward
/// passes the gradient where |x| <= 1.
#[derive(Clone, Debug, Default)]
pub struct SignSte {
    x: Tensor,
}

impl SignSte {
    /// Forward pass.
    pub fn forward(&mut self, x: Tensor, train: bool) -> Tensor {
        let mut y = x.clone();
        y.data.iter_mut().for_each(|v| *v = super::conv::sign(*v));
        if train {
            self.x = x;
        }
        y
    }

    /// Backward pass.
    pub fn backward(&mut self, mut dy: Tensor) -> Tensor {
        for (d, &x) in dy.data.iter_mut().zip(&self.x.data) {
            if x.abs() > 1.0 {
                *d = 0.0;
            }
        }
        dy
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tanh_fast_is_close_to_std_tanh() {
        let mut worst = 0.0f32;
        for i in -20000..=20000 {
            let x = i as f32 * 0.001;
            worst = worst.max((tanh_fast(x) - x.tanh()).abs());
        }
        assert!(worst < 1e-6, "max error {worst}");
        assert_eq!(tanh_fast(0.0), 0.0);
        assert_eq!(tanh_fast(100.0), 1.0);
        assert!(tanh_fast(-1e-30) <= 0.0);
    }

    #[test]
    fn sign_ste_passes_gradient_only_inside_the_unit_interval() {
        let x = Tensor::from_vec(1, 1, 1, 5, vec![-2.0, -1.0, 0.0, 0.5, 1.5]);
        let mut s = SignSte::default();
        let y = s.forward(x, true);
        assert_eq!(y.data, vec![-1.0, -1.0, 1.0, 1.0, 1.0]);
        let g = s.backward(Tensor::from_vec(1, 1, 1, 5, vec![1.0; 5]));
        assert_eq!(g.data, vec![0.0, 1.0, 1.0, 1.0, 0.0]);
    }
}
