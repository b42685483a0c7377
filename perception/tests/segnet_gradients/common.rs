//! The finite-difference comparison every check here uses, and its inputs.

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use roboloop_perception::segnet::Tensor;

pub(crate) fn random_tensor(
    rng: &mut ChaCha8Rng,
    n: usize,
    c: usize,
    h: usize,
    w: usize,
) -> Tensor {
    let data = (0..n * c * h * w)
        .map(|_| rng.random_range(-1.5..1.5))
        .collect();
    Tensor::from_vec(n, c, h, w, data)
}

pub(crate) fn dot(a: &Tensor, b: &[f32]) -> f64 {
    a.data
        .iter()
        .zip(b)
        .map(|(x, y)| f64::from(*x) * f64::from(*y))
        .sum()
}

/// Compares `analytic` with centred differences of `f` over `x` (at most `max` entries).
pub(crate) fn check(
    what: &str,
    x: &mut [f32],
    analytic: &[f32],
    eps: f32,
    tol: f64,
    mut f: impl FnMut(&[f32]) -> f64,
) {
    let step = (x.len() / 40).max(1);
    for i in (0..x.len()).step_by(step) {
        let orig = x[i];
        x[i] = orig + eps;
        let up = f(x);
        x[i] = orig - eps;
        let down = f(x);
        x[i] = orig;
        let fd = (up - down) / (2.0 * f64::from(eps));
        let a = f64::from(analytic[i]);
        let err = (fd - a).abs() / (1.0f64).max(fd.abs()).max(a.abs());
        assert!(
            err < tol,
            "{what}[{i}]: finite difference {fd:.6}, analytic {a:.6}"
        );
    }
}

/// `L = sum r_i y_i` with every |r_i| in [1, 2], so that each gradient entry the layers
/// below produce has magnitude 1 or more and [`check`]'s tolerance is relative there.
pub(crate) fn large_weights(rng: &mut ChaCha8Rng, n: usize) -> Vec<f32> {
    (0..n)
        .map(|_| {
            let m = rng.random_range(1.0..2.0);
            if rng.random_bool(0.5) { m } else { -m }
        })
        .collect()
}

/// [`check`] at tolerance `tol` passes, and fails against the same gradient 1 % off
/// wherever the analytic entry is 1 or more in magnitude (asserted to be at least `min`
/// entries), so an error of 1 % in these backward passes fails the check.
pub(crate) fn check_strict(
    what: &str,
    x: &Tensor,
    dx: &Tensor,
    min: usize,
    f: impl Fn(&[f32]) -> f64 + Copy,
) {
    let tol = 2e-3;
    let mut xv = x.data.clone();
    check(what, &mut xv, &dx.data, 1e-3, tol, f);
    let step = (x.data.len() / 40).max(1);
    let mut large = 0;
    for i in (0..x.data.len()).step_by(step) {
        let a = f64::from(dx.data[i]);
        if a.abs() < 1.0 {
            continue;
        }
        let mut v = x.data.clone();
        v[i] += 1e-3;
        let up = f(&v);
        v[i] -= 2e-3;
        let fd = (up - f(&v)) / 2e-3;
        let err = (fd - 1.01 * a).abs() / fd.abs().max(1.01 * a.abs());
        assert!(err > tol, "{what}[{i}]: a 1 % error would pass");
        large += 1;
    }
    assert!(large >= min, "{what}: only {large} large entries");
}
