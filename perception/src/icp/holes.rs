//! Sliding a registration along the part's surface until its holes are empty.
//!
//! A flat plate pins a registration's tilt and height firmly, but its in-plane position
//! only through the outline and the holes, a small part of the points: with a learned mask
//! that blurs the outline, ICP can settle 5-15 mm off with a residual under a millimetre.
//! The holes are then on solid surface, and the scan's surface points lie inside them. The
//! right pose is where every hole is empty while solid surface surrounds it, so
//! [`slide_to_empty_holes`] searches shifts along the surface and turns about its normal
//! for the fewest scan points in the holes, among poses that keep surface around each
//! hole (an annulus of 2-3 hole radii holding at least half the points it holds at the
//! registered pose, so that holes pushed off the part, where nothing is, do not count as
//! empty), and returns the middle of the best poses.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// Where [`slide_to_empty_holes`] searches.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HoleSlideParams {
    /// Shifts along the surface up to this far, metres (default 0.032).
    pub reach_m: f64,
    /// Grid step of the coarse search's shifts, metres (default 0.002; the caller's hole
    /// radius should exceed it, so that the empty poses are not stepped over).
    pub step_m: f64,
    /// Grid step of the fine search, over one coarse step around the coarse pose, metres
    /// (default 0.0005).
    pub fine_step_m: f64,
    /// Turns about the surface normal up to this, degrees (default 8).
    pub turn_deg: f64,
    /// Turn step of the coarse search, degrees (default 1; the fine search turns by up
    /// to one coarse step in quarter steps).
    pub turn_step_deg: f64,
    /// Search only when the registered holes hold more than this many scan points
    /// (default 4): a registration whose holes are empty is kept as it is.
    pub min_points_in_holes: usize,
}

impl Default for HoleSlideParams {
    fn default() -> Self {
        Self {
            reach_m: 0.032,
            step_m: 0.002,
            fine_step_m: 0.0005,
            turn_deg: 8.0,
            turn_step_deg: 1.0,
            min_points_in_holes: 4,
        }
    }
}

/// What [`slide_to_empty_holes`] found.
#[derive(Clone, Debug, PartialEq)]
pub struct HoleSlide {
    /// The corrected `scene_from_model`.
    pub scene_from_model: Isometry3<f64>,
    /// Scan points in the holes at the registered pose and at the corrected one.
    pub points_in_holes: (usize, usize),
    /// The correction's shift along the surface, metres, and turn, radians.
    pub shift_m: f64,
    /// See `shift_m`.
    pub turn_rad: f64,
}

/// One scan point near a hole, in that hole's registered frame.
struct Near {
    hole: usize,
    p: Point3<f64>,
}

/// Searches the registration `scene_from_model` for empty holes (module docs): `holes`
/// are `model_from_hole` (z out of the part), a point is in a hole within `radius_m` of
/// its axis and `tolerance_m` of its entry plane, `hole_radius_m` scales the support
/// annulus. `None` when the registered holes already hold at most
/// `params.min_points_in_holes` points, or no pose in reach empties them further.
pub fn slide_to_empty_holes(
    scene: &[Point3<f64>],
    scene_from_model: &Isometry3<f64>,
    holes: &[Isometry3<f64>],
    radius_m: f64,
    hole_radius_m: f64,
    tolerance_m: f64,
    params: &HoleSlideParams,
) -> Option<HoleSlide> {
    let searchable = params.step_m > 0.0 && params.reach_m >= 0.0 && params.reach_m.is_finite();
    if holes.is_empty() || !searchable {
        return None;
    }
    let frames: Vec<Isometry3<f64>> = holes.iter().map(|h| scene_from_model * h).collect();
    // The search frame: origin at the holes' centroid, z the mean hole axis.
    let centre = frames
        .iter()
        .map(|f| f.translation.vector)
        .sum::<Vector3<f64>>()
        / frames.len() as f64;
    let normal = frames
        .iter()
        .map(|f| f.rotation * Vector3::z())
        .sum::<Vector3<f64>>()
        .try_normalize(1e-9)?;
    let (inner, outer) = (2.0 * hole_radius_m, 3.0 * hole_radius_m);
    let (radius2, inner2, outer2) = (radius_m * radius_m, inner * inner, outer * outer);
    let reach = params.reach_m + outer;
    // Each point near a hole, in that hole's frame (the nearest hole within reach).
    let near: Vec<Near> = scene
        .iter()
        .filter_map(|p| {
            frames
                .iter()
                .enumerate()
                .map(|(i, f)| (i, f.inverse_transform_point(p)))
                .filter(|(_, q)| q.z.abs() <= 3.0 * tolerance_m && q.x.hypot(q.y) <= reach)
                .min_by(|a, b| a.1.coords.xy().norm().total_cmp(&b.1.coords.xy().norm()))
                .map(|(hole, p)| Near { hole, p })
        })
        .collect();
    // Counts at the pose `delta` (applied in the scene, about `centre`).
    let counts = |delta: &Isometry3<f64>| {
        let mut in_holes = 0usize;
        let mut support = vec![0usize; frames.len()];
        // A point q in hole i's registered frame is, in the moved hole's frame,
        // hole^-1 delta^-1 hole q.
        let moved: Vec<Isometry3<f64>> = frames
            .iter()
            .map(|f| f.inverse() * delta.inverse() * f)
            .collect();
        for n in &near {
            let q = moved[n.hole] * n.p;
            if q.z.abs() > tolerance_m {
                continue;
            }
            let r = q.x.hypot(q.y);
            if r <= radius_m {
                in_holes += 1;
            } else if (inner..=outer).contains(&r) {
                support[n.hole] += 1;
            }
        }
        (in_holes, support)
    };
    let identity = Isometry3::identity();
    let (start_in_holes, start_support) = counts(&identity);
    if start_in_holes <= params.min_points_in_holes {
        return None;
    }
    // An in-plane basis.
    let u = normal
        .cross(&Vector3::x())
        .try_normalize(1e-6)
        .unwrap_or_else(|| normal.cross(&Vector3::y()).normalize());
    let v = normal.cross(&u);
    let delta_at = |turn: f64, a: f64, b: f64| {
        let rot = UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_unchecked(normal), turn);
        // Rotate about the centre, then shift: x -> centre + R (x - centre) + a u + b v.
        let t = centre - rot * centre + a * u + b * v;
        Isometry3::from_parts(Translation3::from(t), rot)
    };
    // The fewest points in the holes over a grid of poses (turn, a, b) around `at`, and
    // the pose that stands for them: the middle of the best poses if it is one of them
    // (they form one region), else the best pose nearest `at`.
    let search = |at: (f64, f64, f64), reach: f64, step: f64, turn: f64, turn_step: f64| {
        let shifts = (reach / step).floor() as i64;
        let turns = if turn_step > 0.0 {
            (turn / turn_step).floor() as i64
        } else {
            0
        };
        let mut best = usize::MAX;
        let mut plateau: Vec<(f64, f64, f64)> = Vec::new();
        let mut turned = vec![Point3::origin(); near.len()];
        let mut support = vec![0usize; frames.len()];
        for k in -turns..=turns {
            let t = at.0 + (k as f64 * turn_step).to_radians();
            // For one turn, a point's place in its moved hole's frame is affine in the
            // shift: hole^-1 delta(t, a, b)^-1 hole q = moved q - a du - b dv, with
            // `moved` the pose at no shift and du, dv the shift axes in that frame.
            let rot = UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_unchecked(normal), t);
            let axes: Vec<(Vector3<f64>, Vector3<f64>)> = frames
                .iter()
                .map(|f| {
                    let back = f.rotation.inverse() * rot.inverse();
                    (back * u, back * v)
                })
                .collect();
            let at_turn = delta_at(t, 0.0, 0.0);
            let moved: Vec<Isometry3<f64>> = frames
                .iter()
                .map(|f| f.inverse() * at_turn.inverse() * f)
                .collect();
            for (p, n) in turned.iter_mut().zip(&near) {
                *p = moved[n.hole] * n.p;
            }
            for i in -shifts..=shifts {
                for j in -shifts..=shifts {
                    let (a, b) = (at.1 + i as f64 * step, at.2 + j as f64 * step);
                    let mut n_in = 0usize;
                    support.fill(0);
                    for (p, n) in turned.iter().zip(&near) {
                        let (du, dv) = &axes[n.hole];
                        let q = p.coords - a * du - b * dv;
                        if q.z.abs() > tolerance_m {
                            continue;
                        }
                        let r2 = q.x * q.x + q.y * q.y;
                        if r2 <= radius2 {
                            n_in += 1;
                        } else if (inner2..=outer2).contains(&r2) {
                            support[n.hole] += 1;
                        }
                    }
                    let n = n_in;
                    let supported = support
                        .iter()
                        .zip(&start_support)
                        .all(|(&s, &s0)| 2 * s >= s0);
                    if !supported || n > best {
                        continue;
                    }
                    if n < best {
                        best = n;
                        plateau.clear();
                    }
                    plateau.push((t, a, b));
                }
            }
        }
        let m = plateau.len() as f64;
        let mean = plateau.iter().fold((0.0, 0.0, 0.0), |s, p| {
            (s.0 + p.0 / m, s.1 + p.1 / m, s.2 + p.2 / m)
        });
        let pose = if counts(&delta_at(mean.0, mean.1, mean.2)).0 <= best {
            mean
        } else {
            let from_at = |p: &(f64, f64, f64)| (p.1 - at.1).hypot(p.2 - at.2);
            *plateau
                .iter()
                .min_by(|x, y| from_at(x).total_cmp(&from_at(y)))
                .unwrap_or(&mean)
        };
        (!plateau.is_empty()).then_some((best, pose))
    };
    // Coarse over the whole reach, then fine around the coarse pose.
    let (coarse_best, coarse) = search(
        (0.0, 0.0, 0.0),
        params.reach_m,
        params.step_m,
        params.turn_deg,
        params.turn_step_deg,
    )?;
    let fine_step = params.fine_step_m.clamp(1e-5, params.step_m);
    let (best, (turn, a, b)) = search(
        coarse,
        params.step_m,
        fine_step,
        params.turn_step_deg,
        params.turn_step_deg / 4.0,
    )
    .filter(|f| f.0 <= coarse_best)
    .unwrap_or((coarse_best, coarse));
    if best >= start_in_holes {
        return None;
    }
    let delta = delta_at(turn, a, b);
    Some(HoleSlide {
        scene_from_model: delta * scene_from_model,
        points_in_holes: (start_in_holes, counts(&delta).0),
        shift_m: a.hypot(b),
        turn_rad: turn,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A flat plate (top face z = 0) with three holes of radius 5 mm, sampled every 1 mm.
    fn plate() -> (Vec<Point3<f64>>, Vec<Isometry3<f64>>) {
        let holes = [[-0.04, 0.02], [0.03, 0.025], [0.01, -0.03]];
        let r = 0.005;
        let mut pts = Vec::new();
        for i in -60..=60 {
            for j in -50..=50 {
                let (x, y) = (i as f64 * 0.001, j as f64 * 0.001);
                if holes.iter().all(|h| (x - h[0]).hypot(y - h[1]) > r) {
                    pts.push(Point3::new(x, y, 0.0));
                }
            }
        }
        let frames = holes
            .iter()
            .map(|h| Isometry3::translation(h[0], h[1], 0.0))
            .collect();
        (pts, frames)
    }

    #[test]
    fn a_registration_off_along_the_surface_slides_back_onto_its_holes() {
        let (scene, holes) = plate();
        let params = HoleSlideParams::default();
        // The registration believes the part 7 mm and 4 mm off, turned by 1 degree.
        let off = Isometry3::from_parts(
            Translation3::new(0.007, -0.004, 0.0),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 1.0_f64.to_radians()),
        );
        let slide = slide_to_empty_holes(&scene, &off, &holes, 0.003, 0.005, 0.001, &params)
            .expect("slides");
        assert!(slide.points_in_holes.0 > 50, "{slide:?}");
        assert_eq!(slide.points_in_holes.1, 0, "{slide:?}");
        for h in &holes {
            let err = (slide.scene_from_model * h).translation.vector - h.translation.vector;
            assert!(err.norm() < 0.001, "hole {h:?} off by {err:?} ({slide:?})");
        }
        // The right registration is left alone.
        let right = Isometry3::identity();
        assert!(
            slide_to_empty_holes(&scene, &right, &holes, 0.003, 0.005, 0.001, &params).is_none()
        );
    }

    #[test]
    fn holes_pushed_off_the_part_do_not_count_as_empty() {
        // Only the plate left of x = -0.03 was scanned, 5 mm beyond the hole's edge, and the
        // registration is 6 mm off. Sliding the hole past the scan's edge would also empty
        // it: the support annulus rules that out, and the slide finds the true pose.
        let (scene, holes) = plate();
        let half: Vec<Point3<f64>> = scene.into_iter().filter(|p| p.x < -0.03).collect();
        let off = Isometry3::translation(-0.006, 0.0, 0.0);
        let params = HoleSlideParams {
            reach_m: 0.025,
            turn_deg: 0.0,
            ..HoleSlideParams::default()
        };
        let slide = slide_to_empty_holes(&half, &off, &holes[..1], 0.003, 0.005, 0.001, &params)
            .expect("slides");
        let err =
            (slide.scene_from_model * holes[0]).translation.vector - holes[0].translation.vector;
        assert!(err.norm() < 0.001, "off by {err:?} ({slide:?})");
    }
}
