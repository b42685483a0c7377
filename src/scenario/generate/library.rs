//! The rooms' obstacle library: boxes, cylinders, balls, capsules, thin poles, low steps,
//! tables and chairs on legs, meshes, and rugs (class `Floor`).

use std::f64::consts::{FRAC_PI_2, TAU};

use rand::Rng;
use rand::seq::IndexedRandom;
use rand_chacha::ChaCha8Rng;
use roboloop_sim::{Appearance, SemanticClass, ShapeSpec, TextureKind};

use super::colour;
use super::layout::{Footprint, Plan};
use super::looks::{Materials, any_look};
use super::rooms::{RoomsSpec, random_point};
use crate::scenario::ObstacleSpec;

/// A placed object: its parts, the area it takes up (for placement) and what of it stands
/// on the floor (for the path check; a table's legs, not its top).
pub(super) struct Object {
    pub(super) parts: Vec<ObstacleSpec>,
    pub(super) extent: Vec<Footprint>,
    pub(super) floor: Vec<Footprint>,
}

fn part(
    name: String,
    shape: ShapeSpec,
    position_m: [f64; 3],
    rpy_deg: [f64; 3],
    appearance: Appearance,
) -> ObstacleSpec {
    ObstacleSpec {
        name,
        shape,
        position_m,
        rpy_deg,
        appearance,
        class: SemanticClass::Obstacle,
        friction: 0.8,
        motion: None,
    }
}

/// Obstacle `k` of the library at `p`.
pub(super) fn draw_object(
    spec: &RoomsSpec,
    k: usize,
    p: [f64; 2],
    rng: &mut ChaCha8Rng,
    materials: &Materials,
    look_rng: &mut ChaCha8Rng,
) -> Object {
    let mut kinds = vec!["box", "box", "cylinder", "cylinder", "ball", "capsule"];
    if spec.poles {
        kinds.push("pole");
    }
    if spec.steps {
        kinds.push("step");
    }
    if spec.furniture {
        kinds.extend(["table", "chair"]);
    }
    if !spec.meshes.is_empty() {
        kinds.push("mesh");
    }
    let kind = *kinds.choose(rng).unwrap_or(&"box");
    let yaw = rng.random_range(0.0..TAU);
    let look = materials.obstacle(look_rng);
    let name = format!("{kind}{k}");
    let (shape, z, rpy, footprint) = match kind {
        "box" | "step" => box_like(kind == "step", p, yaw, rng),
        "cylinder" | "pole" => upright(kind == "pole", p, rng),
        "ball" => ball(p, rng),
        "capsule" => capsule(p, yaw, rng),
        "mesh" => mesh(spec, p, yaw, rng),
        _ => return furniture(kind == "chair", &name, p, yaw, rng, look),
    };
    Object {
        parts: vec![part(name, shape, [p[0], p[1], z], rpy, look)],
        extent: vec![footprint.clone()],
        floor: vec![footprint],
    }
}

/// One shape standing on its own: the shape, its centre height, its roll, pitch and
/// yaw (degrees) and its floor footprint.
type Single = (ShapeSpec, f64, [f64; 3], Footprint);

/// A box, or a low step, of the library at `p`.
fn box_like(step: bool, p: [f64; 2], yaw: f64, rng: &mut ChaCha8Rng) -> Single {
    let (lo, hi, hz) = if step {
        (0.15, 0.5, rng.random_range(0.0075..=0.02))
    } else {
        (0.05, 0.3, rng.random_range(0.05..=0.4))
    };
    let half = [rng.random_range(lo..=hi), rng.random_range(lo..=hi)];
    (
        ShapeSpec::Box {
            half_extents_m: [half[0], half[1], hz],
        },
        hz,
        [0.0, 0.0, yaw.to_degrees()],
        Footprint::Rect {
            centre: p,
            half,
            yaw,
        },
    )
}

/// An upright cylinder, or a thin pole, of the library at `p`.
fn upright(pole: bool, p: [f64; 2], rng: &mut ChaCha8Rng) -> Single {
    let (radius_m, half_height_m) = if pole {
        (rng.random_range(0.01..=0.025), rng.random_range(0.3..=0.7))
    } else {
        (rng.random_range(0.04..=0.25), rng.random_range(0.05..=0.4))
    };
    (
        ShapeSpec::Cylinder {
            radius_m,
            half_height_m,
        },
        half_height_m,
        [0.0; 3],
        Footprint::Disc {
            centre: p,
            radius: radius_m,
        },
    )
}

/// A ball on the floor at `p`.
fn ball(p: [f64; 2], rng: &mut ChaCha8Rng) -> Single {
    let radius_m = rng.random_range(0.05..=0.25);
    (
        ShapeSpec::Ball { radius_m },
        radius_m,
        [0.0; 3],
        Footprint::Disc {
            centre: p,
            radius: radius_m,
        },
    )
}

/// A capsule at `p`, upright or lying along `yaw`.
fn capsule(p: [f64; 2], yaw: f64, rng: &mut ChaCha8Rng) -> Single {
    let (radius_m, half_height_m) = (rng.random_range(0.04..=0.15), rng.random_range(0.05..=0.3));
    let shape = ShapeSpec::Capsule {
        radius_m,
        half_height_m,
    };
    if rng.random::<bool>() {
        (
            shape,
            half_height_m + radius_m,
            [0.0; 3],
            Footprint::Disc {
                centre: p,
                radius: radius_m,
            },
        )
    } else {
        // Lying on its side along its yaw.
        (
            shape,
            radius_m,
            [90.0, 0.0, (yaw - FRAC_PI_2).to_degrees()],
            Footprint::Rect {
                centre: p,
                half: [half_height_m + radius_m, radius_m],
                yaw,
            },
        )
    }
}

/// One of the spec's meshes at `p`.
fn mesh(spec: &RoomsSpec, p: [f64; 2], yaw: f64, rng: &mut ChaCha8Rng) -> Single {
    let path = spec.meshes.choose(rng).cloned().unwrap_or_default();
    let scale = rng.random_range(0.2..=0.5);
    (
        ShapeSpec::Mesh {
            path,
            scale,
            convex: true,
        },
        0.0,
        [0.0, 0.0, yaw.to_degrees()],
        Footprint::Disc {
            centre: p,
            radius: 0.5 * scale * 2f64.sqrt(),
        },
    )
}

/// A table (top on four legs) or a chair (seat on four legs, with a back).
fn furniture(
    chair: bool,
    name: &str,
    p: [f64; 2],
    yaw: f64,
    rng: &mut ChaCha8Rng,
    look: Appearance,
) -> Object {
    let (half, height, leg_r) = if chair {
        let h = rng.random_range(0.18..=0.25);
        (
            [h, h],
            rng.random_range(0.4..=0.48),
            rng.random_range(0.01..=0.02),
        )
    } else {
        (
            [rng.random_range(0.3..=0.6), rng.random_range(0.25..=0.45)],
            rng.random_range(0.4..=0.75),
            rng.random_range(0.015..=0.03),
        )
    };
    let thickness = rng.random_range(0.02..=0.04);
    let (s, c) = yaw.sin_cos();
    let at = |u: f64, v: f64| [p[0] + c * u - s * v, p[1] + s * u + c * v];
    let rpy = [0.0, 0.0, yaw.to_degrees()];
    let mut parts = vec![part(
        format!("{name}_top"),
        ShapeSpec::Box {
            half_extents_m: [half[0], half[1], 0.5 * thickness],
        },
        [p[0], p[1], height - 0.5 * thickness],
        rpy,
        look,
    )];
    let mut floor = Vec::new();
    let leg_half = 0.5 * (height - thickness);
    for (i, (su, sv)) in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)]
        .into_iter()
        .enumerate()
    {
        let q = at(su * (half[0] - leg_r - 0.02), sv * (half[1] - leg_r - 0.02));
        parts.push(part(
            format!("{name}_leg{i}"),
            ShapeSpec::Cylinder {
                radius_m: leg_r,
                half_height_m: leg_half,
            },
            [q[0], q[1], leg_half],
            [0.0; 3],
            look,
        ));
        floor.push(Footprint::Disc {
            centre: q,
            radius: leg_r,
        });
    }
    if chair {
        let back_height = rng.random_range(0.3..=0.45);
        let q = at(-half[0] + 0.5 * thickness, 0.0);
        parts.push(part(
            format!("{name}_back"),
            ShapeSpec::Box {
                half_extents_m: [0.5 * thickness, half[1], 0.5 * back_height],
            },
            [q[0], q[1], height + 0.5 * back_height],
            rpy,
            look,
        ));
    }
    Object {
        parts,
        extent: vec![Footprint::Rect {
            centre: p,
            half,
            yaw,
        }],
        floor,
    }
}

/// A rug or decal: a 3 mm slab of class `Floor`.
pub(super) fn rug(
    k: usize,
    plan: &Plan,
    rng: &mut ChaCha8Rng,
    materials: &Materials,
) -> ObstacleSpec {
    let p = random_point(plan, rng);
    let half = [rng.random_range(0.2..=1.0), rng.random_range(0.2..=0.8)];
    let mut look = any_look(rng, &TextureKind::ALL, 0.8, [0.1, 0.95]);
    if rng.random::<f64>() < 0.3 {
        look.color = colour::near(rng, materials.floor.color, 0.15);
    }
    ObstacleSpec {
        name: format!("rug{k}"),
        shape: ShapeSpec::Box {
            half_extents_m: [half[0], half[1], 0.0015],
        },
        position_m: [p[0], p[1], 0.0015],
        rpy_deg: [0.0, 0.0, rng.random_range(0.0..180.0)],
        appearance: look,
        class: SemanticClass::Floor,
        friction: 0.8,
        motion: None,
    }
}
