//! Camera sensor effects applied on the CPU after rendering: lens blur, exposure, brightness
//! and Gaussian read noise.
//!
//! Order, as in a camera: blur (optics), then exposure and brightness (gain and offset),
//! then noise (sensor), then rounding back to 8 bits. Only the RGB channels change; alpha,
//! labels and depth are untouched. Given the same rng state the output bytes are the same on
//! every machine (plain f32 arithmetic in a fixed order; no threads).

use rand::Rng;

use crate::frame::Frame;

/// Parameters of [`apply_sensor_effects`]. Non-finite or out-of-range values mean "no
/// effect" for that term, so bad numbers never crash a run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SensorEffects {
    /// Standard deviation of additive Gaussian noise on the 0..1 colour scale (typical
    /// 0.005-0.03); 0 = none.
    pub noise_std: f32,
    /// Standard deviation of the Gaussian blur in pixels (typical 0.5-1.5); 0 = none.
    pub blur_sigma_px: f32,
    /// Gain on the colour, 1 = none (0.5 = one stop darker).
    pub exposure: f32,
    /// Offset added on the 0..1 scale after the gain, 0 = none.
    pub brightness: f32,
}

impl Default for SensorEffects {
    /// No effect at all.
    fn default() -> Self {
        Self {
            noise_std: 0.0,
            blur_sigma_px: 0.0,
            exposure: 1.0,
            brightness: 0.0,
        }
    }
}

impl SensorEffects {
    fn noise(&self) -> Option<f32> {
        (self.noise_std.is_finite() && self.noise_std > 0.0).then_some(self.noise_std)
    }

    fn blur(&self) -> Option<f32> {
        (self.blur_sigma_px.is_finite() && self.blur_sigma_px > 0.0).then_some(self.blur_sigma_px)
    }

    fn gain_offset(&self) -> (f32, f32) {
        let gain = if self.exposure.is_finite() {
            self.exposure.max(0.0)
        } else {
            1.0
        };
        let offset = if self.brightness.is_finite() {
            self.brightness
        } else {
            0.0
        };
        (gain, offset)
    }

    /// True when applying these effects changes nothing.
    pub fn is_identity(&self) -> bool {
        self.noise().is_none() && self.blur().is_none() && self.gain_offset() == (1.0, 0.0)
    }
}

/// Applies `effects` to `frame.color_rgba` in place, drawing noise from `rng`. `scratch` is
/// reused between calls (it grows to 6 floats per pixel when blurring, else stays empty).
pub fn apply_sensor_effects(
    frame: &mut Frame,
    effects: &SensorEffects,
    rng: &mut impl Rng,
    scratch: &mut Vec<f32>,
) {
    if effects.is_identity() {
        return;
    }
    let (w, h) = (frame.width as usize, frame.height as usize);
    let n = (w * h).min(frame.color_rgba.len() / 4);
    let (gain, offset) = effects.gain_offset();
    let noise = effects.noise();
    let mut gauss = GaussianPairs::default();
    let mut finish = |v: f32, rng: &mut _| {
        let mut v = v * gain + offset;
        if let Some(std) = noise {
            v += std * gauss.next(rng);
        }
        (v.clamp(0.0, 1.0) * 255.0).round() as u8
    };
    let Some(sigma) = effects.blur() else {
        for px in frame.color_rgba[..4 * n].chunks_exact_mut(4) {
            for c in &mut px[..3] {
                *c = finish(f32::from(*c) / 255.0, rng);
            }
        }
        return;
    };
    let radius = ((3.0 * sigma).ceil() as usize).clamp(1, w.max(h).max(1));
    scratch.clear();
    scratch.resize(6 * n + radius + 1, 0.0);
    let (image, rest) = scratch.split_at_mut(3 * n);
    let (temp, kernel) = rest.split_at_mut(3 * n);
    gaussian_kernel(sigma, kernel);
    for (dst, px) in image
        .chunks_exact_mut(3)
        .zip(frame.color_rgba.chunks_exact(4))
    {
        for c in 0..3 {
            dst[c] = f32::from(px[c]) / 255.0;
        }
    }
    // Horizontal pass image -> temp, vertical pass temp -> image; edges clamp.
    blur_pass(image, temp, kernel, w, h, 3, 3 * w);
    blur_pass(temp, image, kernel, h, w, 3 * w, 3);
    for (px, src) in frame.color_rgba[..4 * n]
        .chunks_exact_mut(4)
        .zip(image.chunks_exact(3))
    {
        for c in 0..3 {
            px[c] = finish(src[c], rng);
        }
    }
}

/// Normalised half kernel: `kernel[k]` weights offsets +-k.
fn gaussian_kernel(sigma: f32, kernel: &mut [f32]) {
    for (k, v) in kernel.iter_mut().enumerate() {
        let x = k as f32 / sigma;
        *v = (-0.5 * x * x).exp();
    }
    let total = kernel[0] + 2.0 * kernel[1..].iter().sum::<f32>();
    for v in kernel.iter_mut() {
        *v /= total;
    }
}

/// 1-D blur along lines of `len` pixels: pixel p of line l is at `l * line_stride + p *
/// pixel_stride` (3 interleaved channels each).
fn blur_pass(
    src: &[f32],
    dst: &mut [f32],
    kernel: &[f32],
    len: usize,
    lines: usize,
    pixel_stride: usize,
    line_stride: usize,
) {
    let last = len.saturating_sub(1) as isize;
    for l in 0..lines {
        let base = l * line_stride;
        for p in 0..len {
            let mut acc = [0.0f32; 3];
            for (k, &wk) in kernel.iter().enumerate() {
                let k = k as isize;
                let taps: &[isize] = if k == 0 { &[0] } else { &[-k, k] };
                for &dk in taps {
                    let q = (p as isize + dk).clamp(0, last) as usize;
                    let i = base + q * pixel_stride;
                    for c in 0..3 {
                        acc[c] += wk * src[i + c];
                    }
                }
            }
            let o = base + p * pixel_stride;
            dst[o..o + 3].copy_from_slice(&acc);
        }
    }
}

/// Standard normal samples by the Box-Muller transform, two per pair of uniforms.
#[derive(Default)]
struct GaussianPairs {
    spare: Option<f32>,
}

impl GaussianPairs {
    fn next(&mut self, rng: &mut impl Rng) -> f32 {
        if let Some(z) = self.spare.take() {
            return z;
        }
        // 1 - u lies in (0, 1], so the logarithm is finite.
        let u1: f32 = 1.0 - rng.random::<f32>();
        let u2: f32 = rng.random::<f32>();
        let r = (-2.0 * u1.ln()).sqrt();
        let (s, c) = (std::f32::consts::TAU * u2).sin_cos();
        self.spare = Some(r * s);
        r * c
    }
}
