//! What generated worlds share: looks (materials, colours), lights and the camera's
//! jitter.

use std::f64::consts::TAU;

use rand::Rng;
use rand::seq::IndexedRandom;
use rand_chacha::ChaCha8Rng;
use roboloop_sim::{Appearance, TextureKind};
use serde::{Deserialize, Serialize};

use super::colour;
use crate::scenario::{CameraSpec, DirectionalLightSpec, LightsSpec};

/// How much the camera differs from the template's, per seed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraJitter {
    /// Mount height, +- metres.
    pub mount_height_m: f64,
    /// Tilt, +- degrees.
    pub tilt_deg: f64,
    /// Horizontal field of view, +- degrees.
    pub fov_deg: f64,
    /// Colour noise standard deviation, drawn from this range.
    pub noise_std: [f64; 2],
    /// Gaussian blur, pixels, drawn from this range.
    pub blur_sigma_px: [f64; 2],
    /// Exposure gain, drawn from this range.
    pub exposure: [f64; 2],
    /// Brightness offset, drawn from this range.
    pub brightness: [f64; 2],
}

impl Default for CameraJitter {
    fn default() -> Self {
        Self {
            mount_height_m: 0.01,
            tilt_deg: 3.0,
            fov_deg: 3.0,
            noise_std: [0.0, 0.03],
            blur_sigma_px: [0.0, 0.8],
            exposure: [0.75, 1.25],
            brightness: [-0.05, 0.05],
        }
    }
}

/// The looks of one world.
pub(super) struct Materials {
    pub(super) floor: Appearance,
    pub(super) wall: Appearance,
    pub(super) similar_probability: f64,
}

impl Materials {
    pub(super) fn draw(similar_probability: f64, rng: &mut ChaCha8Rng) -> Self {
        let floor = any_look(rng, &TextureKind::ALL, 0.6, [0.1, 0.95]);
        let wall_textures = [
            TextureKind::Wall,
            TextureKind::Plain,
            TextureKind::Checkerboard,
            TextureKind::Wood,
            TextureKind::FloorTiles,
            TextureKind::Carpet,
        ];
        let wall = any_look(rng, &wall_textures, 0.5, [0.25, 0.95]);
        Self {
            floor,
            wall,
            similar_probability,
        }
    }

    /// An obstacle's look: close to the floor's with the spec's probability, else any.
    pub(super) fn obstacle(&self, rng: &mut ChaCha8Rng) -> Appearance {
        if rng.random::<f64>() < self.similar_probability {
            let mut look = self.floor;
            look.color = colour::near(rng, self.floor.color, 0.08);
            look.secondary_color = colour::near(rng, self.floor.secondary_color, 0.08);
            if rng.random::<bool>() {
                look.texture = *TextureKind::ALL.choose(rng).unwrap_or(&TextureKind::Plain);
            }
            look
        } else {
            any_look(rng, &TextureKind::ALL, 1.0, [0.05, 1.0])
        }
    }
}

/// A look with a texture from `textures` at a log-uniform scale of 5 cm to 1.5 m.
pub(super) fn any_look(
    rng: &mut ChaCha8Rng,
    textures: &[TextureKind],
    max_saturation: f64,
    value: [f64; 2],
) -> Appearance {
    let color = colour::any(rng, max_saturation, value);
    let secondary_color = if rng.random::<bool>() {
        colour::shade(color, rng.random_range(0.5..=0.9))
    } else {
        colour::any(rng, max_saturation, value)
    };
    Appearance {
        color,
        secondary_color,
        texture: *textures.choose(rng).unwrap_or(&TextureKind::Plain),
        texture_scale_m: (0.05f64.ln() + rng.random::<f64>() * (1.5f64 / 0.05).ln()).exp() as f32,
        specular: rng.random_range(0.0..=0.3) as f32,
    }
}

/// `count` directional lights from above (35-80 degrees below the horizon), each of a
/// black body's colour at a temperature in `kelvin` and an intensity in `intensity`, and
/// an ambient level in `ambient` tinted 30 % towards the first light's colour.
pub(super) fn lights(
    count: [usize; 2],
    kelvin: [f64; 2],
    intensity: [f64; 2],
    ambient: [f64; 2],
    rng: &mut ChaCha8Rng,
) -> LightsSpec {
    let n = rng.random_range(count[0]..=count[1]);
    let directional: Vec<DirectionalLightSpec> = (0..n)
        .map(|_| {
            let azimuth = rng.random_range(0.0..TAU);
            let elevation = rng.random_range(35.0f64..=80.0).to_radians();
            DirectionalLightSpec {
                direction: [
                    elevation.cos() * azimuth.cos(),
                    elevation.cos() * azimuth.sin(),
                    -elevation.sin(),
                ],
                color: colour::blackbody(rng.random_range(kelvin[0]..=kelvin[1])),
                intensity: rng.random_range(intensity[0]..=intensity[1]) as f32,
            }
        })
        .collect();
    let level = rng.random_range(ambient[0]..=ambient[1]);
    let tint = directional
        .first()
        .map_or([1.0; 3], |l| l.color)
        .map(|c| (level * (0.7 + 0.3 * f64::from(c))) as f32);
    LightsSpec {
        ambient: tint,
        directional,
    }
}

/// `cam` with `j` applied: mount height, tilt and field of view moved, sensor effects
/// drawn.
pub(super) fn jitter_camera(j: &CameraJitter, cam: &mut CameraSpec, rng: &mut ChaCha8Rng) {
    let mut pm = |x: f64| {
        if x > 0.0 {
            rng.random_range(-x..=x)
        } else {
            0.0
        }
    };
    cam.mount_position_m[2] += pm(j.mount_height_m);
    cam.tilt_down_deg = (cam.tilt_down_deg + pm(j.tilt_deg)).clamp(-90.0, 90.0);
    cam.fov_deg = (cam.fov_deg + pm(j.fov_deg)).clamp(1.0, 179.0);
    let mut draw = |r: [f64; 2]| rng.random_range(r[0]..=r[1]);
    cam.noise_std = draw(j.noise_std);
    cam.blur_sigma_px = draw(j.blur_sigma_px);
    cam.exposure = draw(j.exposure);
    cam.brightness = draw(j.brightness);
}
