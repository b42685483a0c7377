//! In-memory training data and its augmentation.
//!
//! A [`Dataset`] is a list of equally sized (RGB u8 image, [`Mask`]) pairs; reading files is
//! the caller's business. [`Augment`] applies the seeds' augmentations
//! (irdc-net-mobile-robot.txt Section 3.2 and binary-segnet-mobile-robot.txt Section 4.1):
//! horizontal flips, colour shifts, Gaussian blur with a random sigma (Eq. 2 / Eq. 5) and
//! Gaussian noise, each drawn from the caller's RNG so that a run is reproducible.

use rand::{Rng, seq::SliceRandom};
use rand_chacha::ChaCha8Rng;

use super::error::{Result, SegnetError};
use crate::mask::Mask;

/// One training pair.
#[derive(Clone, Debug, PartialEq)]
pub struct Sample {
    /// Interleaved RGB, `width * height * 3` bytes, row-major, row 0 at the top.
    pub rgb: Vec<u8>,
    /// Ground truth: 1 for the positive class (floor, road, workpiece).
    pub label: Mask,
}

/// Equally sized training pairs.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Dataset {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// The pairs.
    pub samples: Vec<Sample>,
}

impl Dataset {
    /// Checks that every sample has the stated size.
    pub fn new(width: u32, height: u32, samples: Vec<Sample>) -> Result<Self> {
        let d = Self {
            width,
            height,
            samples,
        };
        d.validate()?;
        Ok(d)
    }

    /// Fails on an empty set or a sample of the wrong size.
    pub fn validate(&self) -> Result<()> {
        if self.samples.is_empty() {
            return Err(SegnetError::Dataset("no samples".into()));
        }
        let px = self.width as usize * self.height as usize;
        for (i, s) in self.samples.iter().enumerate() {
            if s.rgb.len() != px * 3 {
                return Err(SegnetError::Dataset(format!(
                    "sample {i}: rgb has {} bytes, {}x{} needs {}",
                    s.rgb.len(),
                    self.width,
                    self.height,
                    px * 3
                )));
            }
            if (s.label.width, s.label.height) != (self.width, self.height) {
                return Err(SegnetError::FrameSize {
                    what: "label mask",
                    expected_width: self.width,
                    expected_height: self.height,
                    width: s.label.width,
                    height: s.label.height,
                });
            }
            s.label.check_size()?;
        }
        Ok(())
    }

    /// Deterministic train/validation split: indices shuffled with `rng`, the last
    /// `round(val_fraction * n)` (at least 1 when `n >= 2` and the fraction is positive)
    /// for validation. The seeds split 9:1 (`val_fraction = 0.1`).
    pub fn split(&self, val_fraction: f32, rng: &mut ChaCha8Rng) -> (Vec<usize>, Vec<usize>) {
        let n = self.samples.len();
        let mut idx: Vec<usize> = (0..n).collect();
        idx.shuffle(rng);
        let mut n_val = (val_fraction.clamp(0.0, 1.0) * n as f32).round() as usize;
        if val_fraction > 0.0 && n >= 2 {
            n_val = n_val.clamp(1, n - 1);
        }
        let val = idx.split_off(n - n_val.min(n));
        (idx, val)
    }
}

/// Augmentation settings; [`Augment::default`] is the seeds' recipe, [`Augment::none`]
/// turns everything off.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Augment {
    /// Flip horizontally with probability 0.5.
    pub flip: bool,
    /// Largest per-channel additive colour shift, in 0-255 units (typical 20).
    pub color_shift: f32,
    /// Largest brightness/contrast gain deviation (typical 0.2: gain in 0.8-1.2).
    pub contrast: f32,
    /// Largest Gaussian-blur sigma in pixels, applied with probability 0.5 (typical 1.2).
    pub blur_sigma_max: f32,
    /// Largest Gaussian-noise sigma in 0-255 units (typical 8).
    pub noise_sigma_max: f32,
}

impl Default for Augment {
    fn default() -> Self {
        Self {
            flip: true,
            color_shift: 20.0,
            contrast: 0.2,
            blur_sigma_max: 1.2,
            noise_sigma_max: 8.0,
        }
    }
}

impl Augment {
    /// No augmentation.
    pub fn none() -> Self {
        Self {
            flip: false,
            color_shift: 0.0,
            contrast: 0.0,
            blur_sigma_max: 0.0,
            noise_sigma_max: 0.0,
        }
    }

    /// Writes an augmented copy of `sample` (`w x h`) into `rgb` and `label`.
    pub fn apply(
        &self,
        sample: &Sample,
        w: usize,
        h: usize,
        rng: &mut ChaCha8Rng,
        rgb: &mut Vec<u8>,
        label: &mut Vec<u8>,
    ) {
        rgb.clear();
        rgb.extend_from_slice(&sample.rgb);
        label.clear();
        label.extend(sample.label.data.iter().map(|&b| u8::from(b != 0)));
        if self.flip && rng.random_bool(0.5) {
            for y in 0..h {
                label[y * w..(y + 1) * w].reverse();
                let row = &mut rgb[y * w * 3..(y + 1) * w * 3];
                for x in 0..w / 2 {
                    for c in 0..3 {
                        row.swap(x * 3 + c, (w - 1 - x) * 3 + c);
                    }
                }
            }
        }
        let mut img: Vec<f32> = rgb.iter().map(|&v| f32::from(v)).collect();
        if self.color_shift > 0.0 || self.contrast > 0.0 {
            let gain = 1.0 + self.contrast * rng.random_range(-1.0f32..=1.0);
            let shift: [f32; 3] =
                std::array::from_fn(|_| self.color_shift * rng.random_range(-1.0f32..=1.0));
            for px in img.chunks_exact_mut(3) {
                for c in 0..3 {
                    px[c] = (px[c] - 128.0) * gain + 128.0 + shift[c];
                }
            }
        }
        if self.blur_sigma_max > 0.0 && rng.random_bool(0.5) {
            let sigma = rng.random_range(0.3f32..=self.blur_sigma_max.max(0.3));
            gaussian_blur(&mut img, w, h, sigma);
        }
        if self.noise_sigma_max > 0.0 {
            let sigma = rng.random_range(0.0f32..=self.noise_sigma_max);
            for v in &mut img {
                *v += sigma * standard_normal(rng);
            }
        }
        for (o, v) in rgb.iter_mut().zip(&img) {
            *o = v.round().clamp(0.0, 255.0) as u8;
        }
    }
}

/// A procedurally generated floor scene for tests, demos and benchmarks: a textured floor
/// below a random horizon (class 1), a plain wall above it and 1-3 random rectangular
/// obstacles standing on the floor (class 0), plus a little pixel noise.
pub fn synthetic_floor_scene(width: u32, height: u32, rng: &mut ChaCha8Rng) -> Sample {
    let (w, h) = (width as usize, height as usize);
    let horizon = rng.random_range(h * 3 / 10..=h / 2);
    let floor: [f32; 3] = std::array::from_fn(|_| rng.random_range(90.0..200.0));
    let wall: [f32; 3] = std::array::from_fn(|_| rng.random_range(20.0..120.0));
    let tile = rng.random_range(3..8usize);
    let mut label = Mask::new(width, height);
    let mut rgb = vec![0u8; w * h * 3];
    let mut obstacles = Vec::new();
    for _ in 0..rng.random_range(1..=3) {
        let ow = rng.random_range(w / 8..=w / 3).max(1);
        let oh = rng.random_range(h / 6..=h / 2).max(1);
        let x0 = rng.random_range(0..w.saturating_sub(ow).max(1));
        let bottom = rng.random_range(horizon + 1..=h).min(h);
        let color: [f32; 3] = std::array::from_fn(|_| rng.random_range(0.0..255.0));
        obstacles.push((x0, bottom.saturating_sub(oh), ow, bottom, color));
    }
    for y in 0..h {
        for x in 0..w {
            let mut c = if y >= horizon {
                let checker = ((x / tile + y / tile) % 2) as f32 * 30.0 - 15.0;
                floor.map(|v| v + checker)
            } else {
                wall
            };
            let mut positive = y >= horizon;
            for &(x0, y0, ow, y1, color) in &obstacles {
                if x >= x0 && x < x0 + ow && y >= y0 && y < y1 {
                    c = color;
                    positive = false;
                }
            }
            label.data[y * w + x] = u8::from(positive);
            for (k, v) in c.iter().enumerate() {
                let noisy = v + 6.0 * standard_normal(rng);
                rgb[(y * w + x) * 3 + k] = noisy.round().clamp(0.0, 255.0) as u8;
            }
        }
    }
    Sample { rgb, label }
}

/// One N(0, 1) draw (Box-Muller).
fn standard_normal(rng: &mut ChaCha8Rng) -> f32 {
    let u1: f32 = rng.random_range(f32::EPSILON..1.0);
    let u2: f32 = rng.random_range(0.0..1.0);
    (-2.0 * u1.ln()).sqrt() * (std::f32::consts::TAU * u2).cos()
}

/// Separable Gaussian blur (irdc-net Eq. 2) of an interleaved RGB float image, radius
/// `ceil(3 sigma)`, edges clamped.
pub fn gaussian_blur(img: &mut [f32], w: usize, h: usize, sigma: f32) {
    let r = (3.0 * sigma).ceil() as isize;
    let kernel: Vec<f32> = (-r..=r)
        .map(|i| (-((i * i) as f32) / (2.0 * sigma * sigma)).exp())
        .collect();
    let norm: f32 = kernel.iter().sum();
    let mut tmp = vec![0.0; img.len()];
    blur_pass(img, &mut tmp, w, h, &kernel, norm, true);
    blur_pass(&tmp, img, w, h, &kernel, norm, false);
}

/// One 1-D pass of [`gaussian_blur`], along x or along y.
fn blur_pass(
    src: &[f32],
    dst: &mut [f32],
    w: usize,
    h: usize,
    kernel: &[f32],
    norm: f32,
    along_x: bool,
) {
    let r = (kernel.len() / 2) as isize;
    for y in 0..h {
        for x in 0..w {
            for c in 0..3 {
                let mut s = 0.0;
                for (k, &kv) in kernel.iter().enumerate() {
                    let o = k as isize - r;
                    let (sx, sy) = if along_x {
                        ((x as isize + o).clamp(0, w as isize - 1) as usize, y)
                    } else {
                        (x, (y as isize + o).clamp(0, h as isize - 1) as usize)
                    };
                    s += kv * src[(sy * w + sx) * 3 + c];
                }
                dst[(y * w + x) * 3 + c] = s / norm;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn blur_keeps_constant_images_and_flip_moves_labels_with_pixels() {
        let mut img = vec![100.0; 5 * 4 * 3];
        gaussian_blur(&mut img, 5, 4, 1.0);
        assert!(img.iter().all(|v| (v - 100.0).abs() < 1e-3));

        let label = Mask::from_fn(4, 2, |x, _| x == 0);
        let mut rgb = vec![0u8; 4 * 2 * 3];
        rgb[0] = 255; // red at (0, 0), where the label is 1
        let s = Sample { rgb, label };
        let aug = Augment {
            flip: true,
            ..Augment::none()
        };
        let (mut r, mut l) = (Vec::new(), Vec::new());
        let mut flipped = false;
        for seed in 0..8 {
            aug.apply(
                &s,
                4,
                2,
                &mut ChaCha8Rng::seed_from_u64(seed),
                &mut r,
                &mut l,
            );
            if l[3] == 1 {
                flipped = true;
                assert_eq!(r[3 * 3], 255);
            } else {
                assert_eq!((l[0], r[0]), (1, 255));
            }
        }
        assert!(flipped);
    }
}
