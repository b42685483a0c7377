//! The world: ground, road, walls, obstacles, lights and the randomisation.

use std::collections::BTreeSet;
use std::path::Path;

use roboloop_sim::{Motion, ShapeSpec};

use super::Checker;
use crate::scenario::schema::*;

/// `generated`: the world is drawn by a generator, so it may be left empty here.
pub(super) fn check_world(c: &mut Checker, w: &WorldSpec, base: &Path, generated: bool) {
    match &w.ground {
        Some(g) => {
            for k in 0..2 {
                c.positive(&format!("world.ground.size_m[{k}]"), g.size_m[k]);
            }
            c.appearance("world.ground.appearance", &g.appearance);
            c.non_negative("world.ground.friction", g.friction);
        }
        None if w.road.is_none() && !generated => {
            c.fail(
                "world",
                "needs a ground (world.ground) or a road (world.road)".into(),
            );
        }
        None => {}
    }
    if let Some(road) = &w.road {
        check_road(c, road);
        c.positive("world.road.width_m", road.width_m);
        c.positive("world.road.sample_spacing_m", road.sample_spacing_m);
        c.non_negative("world.road.ground_margin_m", road.ground_margin_m);
        c.positive("world.road.thickness_m", road.thickness_m);
        if road.points_m.is_empty() {
            c.positive("world.road.length_m", road.length_m);
            c.positive("world.road.min_radius_m", road.min_radius_m);
        } else if road.points_m.len() < 2 {
            c.fail(
                "world.road.points_m",
                "a road needs at least two points".into(),
            );
        }
        for (i, p) in road.points_m.iter().enumerate() {
            for (k, v) in p.iter().enumerate() {
                c.finite(&format!("world.road.points_m[{i}][{k}]"), *v);
            }
        }
    }
    for (i, wall) in w.walls.iter().enumerate() {
        let p = format!("world.walls[{i}]");
        let length = (wall.to_m[0] - wall.from_m[0]).hypot(wall.to_m[1] - wall.from_m[1]);
        if c.finite(&format!("{p}.to_m"), length) && length <= 0.0 {
            c.fail(
                &format!("{p}.to_m"),
                "a wall needs two distinct end points".into(),
            );
        }
        c.positive(&format!("{p}.height_m"), wall.height_m);
        c.positive(&format!("{p}.thickness_m"), wall.thickness_m);
        c.appearance(&format!("{p}.appearance"), &wall.appearance);
    }
    let mut names = BTreeSet::new();
    for (i, o) in w.obstacles.iter().enumerate() {
        let p = format!("world.obstacles[{i}]");
        if !names.insert(o.name.as_str()) {
            c.fail(&format!("{p}.name"), format!("'{}' is used twice", o.name));
        }
        check_shape(c, &format!("{p}.shape"), &o.shape, base);
        for k in 0..3 {
            c.finite(&format!("{p}.position_m[{k}]"), o.position_m[k]);
            c.finite(&format!("{p}.rpy_deg[{k}]"), o.rpy_deg[k]);
        }
        c.appearance(&format!("{p}.appearance"), &o.appearance);
        c.non_negative(&format!("{p}.friction"), o.friction);
        if let Some(Motion::Patrol { to_m, speed_mps }) = &o.motion {
            for (k, v) in to_m.iter().enumerate() {
                c.finite(&format!("{p}.motion.to_m[{k}]"), *v);
            }
            c.positive(&format!("{p}.motion.speed_mps"), *speed_mps);
        }
    }
}

pub(super) fn check_lights(c: &mut Checker, l: &LightsSpec) {
    for (k, v) in l.ambient.iter().enumerate() {
        c.closed_range(&format!("lights.ambient[{k}]"), *v as f64, 0.0, 10.0);
    }
    if l.directional.len() > 8 {
        c.fail(
            "lights.directional",
            format!(
                "{} lights; the renderer takes at most 8",
                l.directional.len()
            ),
        );
    }
    for (i, d) in l.directional.iter().enumerate() {
        let p = format!("lights.directional[{i}]");
        let norm = d.direction.iter().map(|v| v * v).sum::<f64>().sqrt();
        if c.finite(&format!("{p}.direction"), norm) && norm < 1e-9 {
            c.fail(
                &format!("{p}.direction"),
                "a light needs a non-zero direction".into(),
            );
        }
        for (k, v) in d.color.iter().enumerate() {
            c.closed_range(&format!("{p}.color[{k}]"), *v as f64, 0.0, 10.0);
        }
        c.closed_range(&format!("{p}.intensity"), d.intensity as f64, 0.0, 100.0);
    }
}

/// The road's sizes and counts: together they bound its number of samples and objects.
pub(super) fn check_road(c: &mut Checker, road: &roboloop_sim::RoadSpec) {
    let q = "world.road";
    c.closed_range(&format!("{q}.width_m"), road.width_m, 0.1, 1000.0);
    c.closed_range(
        &format!("{q}.sample_spacing_m"),
        road.sample_spacing_m,
        0.01,
        100.0,
    );
    c.closed_range(&format!("{q}.length_m"), road.length_m, 0.0, 1e4);
    c.closed_range(&format!("{q}.lead_in_m"), road.lead_in_m, 0.0, 1e4);
    if road.num_curves > 100 {
        c.fail(
            &format!("{q}.num_curves"),
            format!("{} is out of range [0, 100]", road.num_curves),
        );
    }
    for k in 0..2 {
        c.closed_range(
            &format!("{q}.heading_change_deg[{k}]"),
            road.heading_change_deg[k],
            -360.0,
            360.0,
        );
    }
    c.closed_range(
        &format!("{q}.marking_offset_m"),
        road.marking_offset_m,
        0.01,
        100.0,
    );
    c.closed_range(
        &format!("{q}.grass_scale_m"),
        road.grass_scale_m,
        0.01,
        100.0,
    );
    c.non_negative(&format!("{q}.friction"), road.friction);
    let colors = [
        ("road_color", road.road_color),
        ("paint_color", road.paint_color),
    ]
    .into_iter()
    .chain([
        ("grass_colors[0]", road.grass_colors[0]),
        ("grass_colors[1]", road.grass_colors[1]),
    ]);
    for (name, color) in colors {
        for (k, v) in color.iter().enumerate() {
            c.closed_range(&format!("{q}.{name}[{k}]"), *v as f64, 0.0, 1.0);
        }
    }
}

pub(super) fn check_shape(c: &mut Checker, p: &str, shape: &ShapeSpec, base: &Path) {
    match shape {
        ShapeSpec::Box { half_extents_m } => {
            for (k, v) in half_extents_m.iter().enumerate() {
                c.positive(&format!("{p}.half_extents_m[{k}]"), *v);
            }
        }
        ShapeSpec::Cylinder {
            radius_m,
            half_height_m,
        }
        | ShapeSpec::Capsule {
            radius_m,
            half_height_m,
        } => {
            c.positive(&format!("{p}.radius_m"), *radius_m);
            c.positive(&format!("{p}.half_height_m"), *half_height_m);
        }
        ShapeSpec::Ball { radius_m } => c.positive(&format!("{p}.radius_m"), *radius_m),
        ShapeSpec::Mesh { path, scale, .. } => {
            c.file(&format!("{p}.path"), base, path);
            c.positive(&format!("{p}.scale"), *scale);
        }
    }
}

pub(super) fn check_randomization(c: &mut Checker, r: &RandomizationSpec) {
    c.non_negative("randomization.obstacle_jitter_m", r.obstacle_jitter_m);
    c.non_negative(
        "randomization.obstacle_yaw_jitter_deg",
        r.obstacle_yaw_jitter_deg,
    );
    c.closed_range("randomization.color_jitter", r.color_jitter, 0.0, 1.0);
    for (name, range) in [
        ("light_intensity_scale", r.light_intensity_scale),
        ("camera_noise_std", r.camera_noise_std),
        ("camera_exposure", r.camera_exposure),
        ("camera_brightness", r.camera_brightness),
    ] {
        if let Some([lo, hi]) = range {
            let field = format!("randomization.{name}");
            if name != "camera_brightness" {
                c.non_negative(&format!("{field}[0]"), lo);
                c.non_negative(&format!("{field}[1]"), hi);
            } else {
                c.closed_range(&format!("{field}[0]"), lo, -1.0, 1.0);
                c.closed_range(&format!("{field}[1]"), hi, -1.0, 1.0);
            }
            if lo > hi {
                c.fail(
                    &field,
                    format!("[{lo}, {hi}] is empty (lower bound above upper)"),
                );
            }
        }
    }
}
