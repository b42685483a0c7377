//! The dataset's own randomisation on top of a scenario's: floor textures, obstacle and
//! wall looks, start poses, and composited backgrounds.

use rand::Rng;
use rand::seq::IndexedRandom;
use roboloop_sim::TextureKind;

use super::DatasetOptions;
use crate::rng::stream;
use crate::scenario;

/// Obstacle and wall textures of a wide draw (see [`DatasetOptions::wide_colours`]),
/// besides the floor set.
pub const WIDE_TEXTURES: [TextureKind; 4] = [
    TextureKind::Plain,
    TextureKind::Wall,
    TextureKind::Wood,
    TextureKind::Checkerboard,
];

/// The wide draws of [`DatasetOptions::wide_colours`], from their own stream.
pub(super) fn widen_colours(
    scenario: &mut scenario::Scenario,
    seed: u64,
    options: &DatasetOptions,
) {
    if options.wide_colours <= 0.0 {
        return;
    }
    let mut rng = stream(seed, "dataset-wide-colours");
    let floor = scenario
        .world
        .ground
        .as_ref()
        .map_or([0.5; 3], |g| g.appearance.color);
    let textures: Vec<TextureKind> = WIDE_TEXTURES
        .iter()
        .chain(&options.floor_textures)
        .copied()
        .collect();
    let world = &mut scenario.world;
    let looks = world
        .obstacles
        .iter_mut()
        .map(|o| &mut o.appearance)
        .chain(world.walls.iter_mut().map(|w| &mut w.appearance));
    for a in looks {
        if !rng.random_bool(options.wide_colours) {
            continue;
        }
        let near_floor = rng.random_bool(0.5);
        for (k, c) in a.color.iter_mut().enumerate() {
            *c = if near_floor {
                (floor[k] + rng.random_range(-0.1..=0.1f32)).clamp(0.02, 0.98)
            } else {
                rng.random_range(0.02..=0.98f32)
            };
        }
        for c in &mut a.secondary_color {
            *c = rng.random_range(0.02..=0.98f32);
        }
        if let Some(t) = textures.choose(&mut rng) {
            a.texture = *t;
        }
        a.texture_scale_m = rng.random_range(0.05..=0.5f32);
    }
}

pub(super) fn randomize(scenario: &mut scenario::Scenario, seed: u64, options: &DatasetOptions) {
    let mut rng = stream(seed, "dataset");
    if let Some(g) = scenario.world.ground.as_mut() {
        let ground = &mut g.appearance;
        if let Some(t) = options.floor_textures.choose(&mut rng) {
            ground.texture = *t;
        }
        for c in ground.color.iter_mut().chain(&mut ground.secondary_color) {
            *c = (*c + rng.random_range(-0.2..=0.2f32)).clamp(0.05, 0.95);
        }
        ground.texture_scale_m *= rng.random_range(0.6..=1.6f32);
    }
    if let Some(road) = scenario.world.road.as_mut() {
        // Another road shape, asphalt, paint and grass for every run.
        road.seed = road.seed.wrapping_add(seed);
        let mut jitter = |c: &mut [f32; 3], by: f32| {
            for v in c.iter_mut() {
                *v = (*v + rng.random_range(-by..=by)).clamp(0.02, 0.98);
            }
        };
        jitter(&mut road.road_color, 0.12);
        jitter(&mut road.paint_color, 0.1);
        for g in &mut road.grass_colors {
            jitter(g, 0.15);
        }
        road.width_m *= rng.random_range(0.7..=1.3);
    }
    let rz = &mut scenario.randomization;
    rz.color_jitter = rz.color_jitter.max(0.2);
    rz.obstacle_jitter_m = rz.obstacle_jitter_m.max(0.08);
    rz.obstacle_yaw_jitter_deg = rz.obstacle_yaw_jitter_deg.max(30.0);
    rz.light_intensity_scale = Some([0.6, 1.4]);
    rz.camera_noise_std = Some([0.0, 0.03]);
    rz.camera_exposure = Some([0.8, 1.2]);
    rz.camera_brightness = Some([-0.08, 0.08]);
    for r in &mut scenario.robots {
        if let scenario::RobotKind::Arm(arm) = &mut r.kind {
            // The carbon fibre's tone and sheen vary from part to part.
            let a = &mut arm.workpiece.appearance;
            for c in a.color.iter_mut().chain(&mut a.secondary_color) {
                *c = (*c + rng.random_range(-0.03..=0.05f32)).clamp(0.0, 1.0);
            }
            a.specular = (a.specular + rng.random_range(-0.3..=0.3f32)).clamp(0.0, 1.0);
        }
        r.start.position_m[0] += rng.random_range(-0.1..=0.1);
        r.start.position_m[1] += rng.random_range(-0.1..=0.1);
        r.start.yaw_deg += rng.random_range(-40.0..=40.0);
    }
}

/// Replaces every background pixel (`mask == 0`) of the RGB image `rgb` (`width` wide) by
/// a random procedural background: a two-colour gradient, a checkerboard, random
/// rectangles or stripes, each with pixel noise. The foreground keeps its pixels, so the
/// model learns the part, not the scene around it.
pub(super) fn composite_background(rgb: &mut [u8], mask: &[u8], width: u32, rng: &mut impl Rng) {
    let w = width.max(1) as usize;
    let h = mask.len() / w;
    let mut colour = || -> [f32; 3] { std::array::from_fn(|_| rng.random_range(0.0..=255.0f32)) };
    let (a, b) = (colour(), colour());
    let rects: Vec<([usize; 4], [f32; 3])> = (0..12)
        .map(|_| {
            let x0 = rng.random_range(0..w);
            let y0 = rng.random_range(0..h.max(1));
            let rw = rng.random_range(4..=w / 2 + 4);
            let rh = rng.random_range(4..=h / 2 + 4);
            (
                [x0, y0, x0 + rw, y0 + rh],
                std::array::from_fn(|_| rng.random_range(0.0..=255.0f32)),
            )
        })
        .collect();
    let kind = rng.random_range(0..4u8);
    let period = rng.random_range(4..=24usize);
    let angle = rng.random_range(0.0..std::f32::consts::PI);
    let (s, c) = angle.sin_cos();
    let noise = rng.random_range(0.0..=20.0f32);
    for (i, &m) in mask.iter().enumerate() {
        if m != 0 {
            continue;
        }
        let (x, y) = (i % w, i / w);
        let t = ((x as f32 * c + y as f32 * s) / (w + h) as f32 + 0.5).clamp(0.0, 1.0);
        let base = match kind {
            0 => std::array::from_fn(|k| a[k] + (b[k] - a[k]) * t),
            1 => {
                if ((x / period) + (y / period)) % 2 == 0 {
                    a
                } else {
                    b
                }
            }
            2 => rects
                .iter()
                .rev()
                .find(|(r, _)| x >= r[0] && x < r[2] && y >= r[1] && y < r[3])
                .map_or(a, |(_, col)| *col),
            _ => {
                let u = (x as f32 * c + y as f32 * s) / period as f32;
                if u.rem_euclid(2.0) < 1.0 { a } else { b }
            }
        };
        for k in 0..3 {
            let v = base[k] + noise * (rng.random::<f32>() - 0.5) * 2.0;
            rgb[3 * i + k] = v.clamp(0.0, 255.0) as u8;
        }
    }
}
