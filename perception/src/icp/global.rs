//! Global registration of a scanned part to its CAD model, for a part that rests on a
//! surface whose "up" is the scene's +z (a workpiece on a table): multi-start ICP from
//! principal-axis hypotheses.
//!
//! Input: the scene cloud (the masked, fused scan; any frame with +z up), the CAD model as
//! an [`IcpTarget`] with normals (model frame, +z up), [`RegistrationParams`]. Output:
//! [`Registration`]: `scene_from_model`, its score and the runner-up's.
//!
//! 1. Hypotheses ([`planar_hypotheses`]): the horizontal principal axes of the scene and
//!    of the model give the yaw up to the axis' sign; `turns` yaws a quarter (or half) turn
//!    apart cover that ambiguity (and a near-square part's), each placing the model's
//!    centroid on the scene's.
//! 2. Coarse: point-to-point ICP from every hypothesis on a sparse voxel grid of the scene,
//!    with a wide correspondence gate.
//! 3. Score: the fraction of scene points within `score_distance_m` of the model. Where a
//!    part is symmetric but for its holes, the wrong turn leaves the hole-bottom points a
//!    hole depth away from any model point, so the right turn wins.
//! 4. Fine: point-to-plane ICP (the model's normals) from the two best coarse results, on
//!    the full scene, with a narrow gate; the one with the better score at
//!    `score_distance_m` wins (the coarse scores of the right and the mirrored turn can
//!    lie within a percent of each other: the holes are a small part of the surface). The
//!    other is returned as [`Registration::runner_up`]: a caller that knows where the
//!    part's holes are can ask which of the two leaves them empty ([`points_in_holes`]).
//!    Measured: with a learned mask that drops most hole bottoms, the score alone picked
//!    the mirrored plate in 3 of 51 scans.
//!
//! This replaces feature-based global registration (FPFH + RANSAC) for the one case the
//! simulator needs: the part's up direction is known (it lies on the table) and its
//! footprint is elongated or has a few distinct turns. A part in an arbitrary 3-D
//! orientation needs features; this module says so by scoring, not by guessing: a low
//! best score or a runner-up close to it marks an ambiguous registration.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use super::{IcpError, IcpMethod, IcpParams, IcpTarget, icp};
use crate::pointcloud::{centroid, voxel_downsample};

/// Tuning of [`register_to_model`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RegistrationParams {
    /// Yaw hypotheses per registration, evenly spaced over a full turn (2: the principal
    /// axis' sign; 4: also a near-square footprint).
    pub turns: usize,
    /// Voxel of the sparse scene the coarse stage runs on, metres.
    pub coarse_voxel_m: f64,
    /// The coarse stage (point-to-point).
    pub coarse: IcpParams,
    /// The fine stage (point-to-plane on the model's normals).
    pub fine: IcpParams,
    /// A scene point within this distance of the model counts towards the score, metres.
    pub score_distance_m: f64,
}

impl Default for RegistrationParams {
    fn default() -> Self {
        Self {
            turns: 4,
            coarse_voxel_m: 0.005,
            coarse: IcpParams {
                method: IcpMethod::PointToPoint,
                max_iterations: 40,
                max_correspondence_distance_m: 0.03,
                trim_fraction: 0.7,
                translation_tolerance_m: 1e-6,
                rotation_tolerance_rad: 1e-6,
                min_correspondences: 12,
            },
            fine: IcpParams {
                method: IcpMethod::PointToPlane,
                max_iterations: 30,
                max_correspondence_distance_m: 0.004,
                trim_fraction: 0.9,
                translation_tolerance_m: 1e-7,
                rotation_tolerance_rad: 1e-7,
                min_correspondences: 12,
            },
            score_distance_m: 0.002,
        }
    }
}

/// The result of [`register_to_model`].
#[derive(Clone, Debug, PartialEq)]
pub struct Registration {
    /// The model's pose in the scene.
    pub scene_from_model: Isometry3<f64>,
    /// Fraction of scene points within `score_distance_m` of the registered model.
    pub score: f64,
    /// The winner's coarse-stage score (on the sparse scene, at twice the distance).
    pub coarse_score: f64,
    /// The score of the other refined hypothesis (0 when only one was refined): close
    /// to `score` means the registration is ambiguous.
    pub runner_up_score: f64,
    /// The other refined hypothesis, for a caller that can tell the two apart by
    /// something the score cannot see (a part's holes).
    pub runner_up: Option<RunnerUp>,
    /// RMSE of the fine stage's kept pairs, metres.
    pub rmse_m: f64,
    /// Index of the winning hypothesis.
    pub hypothesis: usize,
    /// Hypotheses tried.
    pub hypotheses: usize,
    /// Scene points used by the fine stage.
    pub scene_points: usize,
}

/// The second refined hypothesis of a [`Registration`].
#[derive(Clone, Debug, PartialEq)]
pub struct RunnerUp {
    /// The model's pose in the scene under this hypothesis.
    pub scene_from_model: Isometry3<f64>,
    /// Its score (see [`Registration::score`]).
    pub score: f64,
    /// Its coarse-stage score.
    pub coarse_score: f64,
    /// RMSE of its fine stage, metres.
    pub rmse_m: f64,
    /// Index of its hypothesis.
    pub hypothesis: usize,
}

/// Angle of the major horizontal principal axis of `points`, radians.
fn major_axis_yaw(points: &[Point3<f64>], c: &Point3<f64>) -> f64 {
    let (mut sxx, mut syy, mut sxy) = (0.0, 0.0, 0.0);
    for p in points {
        let d = p - c;
        sxx += d.x * d.x;
        syy += d.y * d.y;
        sxy += d.x * d.y;
    }
    0.5 * (2.0 * sxy).atan2(sxx - syy)
}

/// `scene_from_model` guesses: the model's centroid on the scene's, its major horizontal
/// axis along the scene's, turned by `k / turns` of a full turn for each `k < turns`.
/// Empty when either cloud is empty.
pub fn planar_hypotheses(
    scene: &[Point3<f64>],
    model: &[Point3<f64>],
    turns: usize,
) -> Vec<Isometry3<f64>> {
    let (Some(cs), Some(cm)) = (centroid(scene), centroid(model)) else {
        return Vec::new();
    };
    let base = major_axis_yaw(scene, &cs) - major_axis_yaw(model, &cm);
    (0..turns.max(1))
        .map(|k| {
            let yaw = base + std::f64::consts::TAU * k as f64 / turns.max(1) as f64;
            let r = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw);
            Isometry3::from_parts(Translation3::from(cs.coords - r * cm.coords), r)
        })
        .collect()
}

/// Fraction of `scene` points within `distance_m` of `model` once moved by
/// `model_from_scene`.
fn score(
    scene: &[Point3<f64>],
    model: &IcpTarget,
    model_from_scene: &Isometry3<f64>,
    distance_m: f64,
) -> f64 {
    if scene.is_empty() {
        return 0.0;
    }
    let d2 = distance_m * distance_m;
    let near = scene
        .iter()
        .filter(|p| model.nearest(&(model_from_scene * *p)).1 <= d2)
        .count();
    near as f64 / scene.len() as f64
}

/// Scene points that lie where the registered model has a hole: within `radius_m` of a
/// hole's axis and within `tolerance_m` of its entry plane (`model_holes`: `model_from_hole`,
/// z out of the part). The right registration sees the holes empty; a mirrored or turned
/// one, whose score can differ from the right one's by under a percent (the holes are a
/// small part of the surface), puts its holes on solid surface.
pub fn points_in_holes(
    scene: &[Point3<f64>],
    scene_from_model: &Isometry3<f64>,
    model_holes: &[Isometry3<f64>],
    radius_m: f64,
    tolerance_m: f64,
) -> usize {
    let hole_from_scene: Vec<Isometry3<f64>> = model_holes
        .iter()
        .map(|h| (scene_from_model * h).inverse())
        .collect();
    scene
        .iter()
        .filter(|p| {
            hole_from_scene.iter().any(|f| {
                let q = f * *p;
                q.z.abs() <= tolerance_m && q.x.hypot(q.y) <= radius_m
            })
        })
        .count()
}

/// Registers the model to the scene (module docs). `model` needs normals for the fine
/// stage. Errors when the scene is empty, no hypothesis converges to enough
/// correspondences, or the fine stage fails.
pub fn register_to_model(
    scene: &[Point3<f64>],
    model: &IcpTarget,
    params: &RegistrationParams,
) -> Result<Registration, IcpError> {
    if scene.is_empty() {
        return Err(IcpError::Empty("scene"));
    }
    let sparse = voxel_downsample(scene, params.coarse_voxel_m);
    let hypotheses = planar_hypotheses(&sparse, model.points(), params.turns);
    let mut results: Vec<(f64, Isometry3<f64>)> = Vec::new();
    let mut last_error = None;
    for h in &hypotheses {
        match icp(&sparse, model, &h.inverse(), &params.coarse) {
            Ok(r) => {
                let s = score(
                    &sparse,
                    model,
                    &r.target_from_source,
                    2.0 * params.score_distance_m,
                );
                results.push((s, r.target_from_source));
            }
            Err(e) => {
                results.push((f64::NEG_INFINITY, h.inverse()));
                last_error = Some(e);
            }
        }
    }
    // The two best coarse results (ties: the lower index), refined and scored on the
    // full scene.
    let mut order: Vec<usize> = (0..results.len())
        .filter(|&i| results[i].0.is_finite())
        .collect();
    order.sort_by(|&a, &b| results[b].0.total_cmp(&results[a].0).then(a.cmp(&b)));
    if order.is_empty() {
        return Err(last_error.unwrap_or(IcpError::Empty("scene")));
    }
    let mut refined: Vec<(f64, usize, super::IcpResult)> = Vec::new();
    let mut fine_error = None;
    for &i in order.iter().take(2) {
        match icp(scene, model, &results[i].1, &params.fine) {
            Ok(fine) => {
                let s = score(
                    scene,
                    model,
                    &fine.target_from_source,
                    params.score_distance_m,
                );
                refined.push((s, i, fine));
            }
            Err(e) => fine_error = Some(e),
        }
    }
    // Best score first; ties keep the better coarse rank.
    refined.sort_by(|a, b| b.0.total_cmp(&a.0));
    let mut refined = refined.into_iter();
    let Some((s, i, fine)) = refined.next() else {
        return Err(fine_error.unwrap_or(IcpError::Empty("scene")));
    };
    let runner_up = refined.next();
    Ok(Registration {
        scene_from_model: fine.target_from_source.inverse(),
        score: s,
        coarse_score: results[i].0,
        runner_up_score: runner_up.as_ref().map_or(0.0, |r| r.0),
        runner_up: runner_up.map(|(score, hypothesis, r)| RunnerUp {
            scene_from_model: r.target_from_source.inverse(),
            score,
            coarse_score: results[hypothesis].0,
            rmse_m: r.rmse_m,
            hypothesis,
        }),
        rmse_m: fine.rmse_m,
        hypothesis: i,
        hypotheses: hypotheses.len(),
        scene_points: scene.len(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 0.3 m x 0.2 m plate, 0.03 m thick, top face at z = 0, with holes (radius 5.5 mm,
    /// 25 mm deep) placed without symmetry; points on a `step` grid, with outward normals.
    /// `visible`: only what a camera above sees (top face and hole bottoms), else all.
    fn plate(step: f64, visible: bool) -> (Vec<Point3<f64>>, Vec<Vector3<f64>>) {
        let holes = [[-0.10, 0.05], [-0.04, -0.05], [0.02, 0.04], [0.08, -0.03]];
        let r = 0.0055;
        let mut pts = Vec::new();
        let mut nrm = Vec::new();
        let n = |a: f64, b: f64| ((b - a) / step).round() as i64;
        for i in 0..=n(-0.15, 0.15) {
            for j in 0..=n(-0.1, 0.1) {
                let (x, y) = (-0.15 + i as f64 * step, -0.1 + j as f64 * step);
                let hole = holes.iter().find(|h| (x - h[0]).hypot(y - h[1]) < r);
                let z = if hole.is_some() { -0.025 } else { 0.0 };
                pts.push(Point3::new(x, y, z));
                nrm.push(Vector3::z());
            }
        }
        if !visible {
            for i in 0..=n(-0.15, 0.15) {
                for k in 0..=n(-0.03, 0.0) {
                    let (x, z) = (-0.15 + i as f64 * step, -0.03 + k as f64 * step);
                    for s in [-1.0, 1.0] {
                        pts.push(Point3::new(x, 0.1 * s, z));
                        nrm.push(Vector3::y() * s);
                    }
                }
            }
            for j in 0..=n(-0.1, 0.1) {
                for k in 0..=n(-0.03, 0.0) {
                    let (y, z) = (-0.1 + j as f64 * step, -0.03 + k as f64 * step);
                    for s in [-1.0, 1.0] {
                        pts.push(Point3::new(0.15 * s, y, z));
                        nrm.push(Vector3::x() * s);
                    }
                }
            }
        }
        (pts, nrm)
    }

    fn registered(yaw: f64) -> (Registration, Isometry3<f64>) {
        let (mp, mn) = plate(0.002, false);
        let model = IcpTarget::new(mp, Some(mn)).expect("model");
        let truth = Isometry3::new(Vector3::new(0.52, -0.07, 0.03), Vector3::z() * yaw);
        // The scene: what the camera sees, on another grid, moved by the truth.
        let (sp, _) = plate(0.0023, true);
        let scene: Vec<Point3<f64>> = sp.iter().map(|p| truth * p).collect();
        let r = register_to_model(&scene, &model, &RegistrationParams::default()).expect("ok");
        (r, truth)
    }

    #[test]
    fn the_plate_is_found_at_any_yaw_despite_its_symmetric_outline() {
        for yaw in [0.3, 2.0, -2.6] {
            let (r, truth) = registered(yaw);
            let err = truth.inverse() * r.scene_from_model;
            // Each hole (the points that matter) lands within a fraction of a millimetre.
            for h in [[-0.10, 0.05], [0.08, -0.03]] {
                let p = Point3::new(h[0], h[1], 0.0);
                let d = (err * p - p).norm();
                assert!(d < 5e-4, "yaw {yaw}: hole off by {d} m ({r:?})");
            }
            assert!(r.score > 0.9, "{r:?}");
            assert!(r.runner_up_score < r.score, "{r:?}");
        }
    }

    #[test]
    fn the_holes_tell_the_right_turn_from_the_runner_up() {
        let holes: Vec<Isometry3<f64>> =
            [[-0.10, 0.05], [-0.04, -0.05], [0.02, 0.04], [0.08, -0.03]]
                .iter()
                .map(|h| Isometry3::translation(h[0], h[1], 0.0))
                .collect();
        // A scene without the hole bottoms (a mask that drops them): the score's one cue.
        let (sp, _) = plate(0.0023, true);
        let truth = Isometry3::new(Vector3::new(0.52, -0.07, 0.03), Vector3::z() * 0.3);
        let scene: Vec<Point3<f64>> = sp
            .iter()
            .filter(|p| p.z == 0.0)
            .map(|p| truth * p)
            .collect();
        assert_eq!(points_in_holes(&scene, &truth, &holes, 0.0035, 0.0015), 0);
        // The outline's other turn puts every hole on solid surface.
        let turned =
            truth * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI);
        let n = points_in_holes(&scene, &turned, &holes, 0.0035, 0.0015);
        // ~7 scene points per 3.5 mm disc on the 2.3 mm grid.
        assert!(n >= 4 * 5, "{n} points in the turned plate's holes");
        // And the registration reports that other turn as its runner-up.
        let (r, _) = registered(0.3);
        let other = r.runner_up.expect("two hypotheses refined");
        assert!(
            other.score <= r.score && other.hypothesis != r.hypothesis,
            "{other:?}"
        );
    }

    #[test]
    fn an_empty_scene_is_an_error() {
        let (mp, mn) = plate(0.004, false);
        let model = IcpTarget::new(mp, Some(mn)).expect("model");
        assert!(register_to_model(&[], &model, &RegistrationParams::default()).is_err());
    }
}
