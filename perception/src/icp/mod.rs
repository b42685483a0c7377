//! Rigid registration of point clouds: point-to-point and point-to-plane ICP, and hole
//! frames from a registered CAD model (`peg-in-hole-segmentation.txt`, Sections 5-6).
//!
//! Input: a `source` cloud, an [`IcpTarget`] (a cloud with a k-d tree and, for
//! point-to-plane, unit normals) and an initial guess of `target_from_source`. Output:
//! [`IcpResult`]: the refined `target_from_source`, the RMSE and fraction of the inliers,
//! the iterations used and whether it converged.
//!
//! Each iteration (Besl and McKay 1992; Chen and Medioni 1992; Chetverikov's trimmed ICP):
//! 1. correspondences: every source point, moved by the current estimate, is paired with
//!    its nearest target point (kiddo's k-d tree);
//! 2. rejection: pairs farther apart than `max_correspondence_distance_m` are dropped, then
//!    only the `trim_fraction` closest of the rest are kept (robust to outliers and partial
//!    overlap);
//! 3. update: point-to-point solves the least-squares rigid motion in closed form (SVD of
//!    the cross-covariance, Arun / Umeyama, without scale); point-to-plane takes one
//!    Gauss-Newton step on `sum ((R p + t - q) . n)^2` in the 6 parameters (rotation
//!    vector, translation), solved by Cholesky, and maps the rotation vector through the
//!    exponential map so the estimate stays a rigid motion;
//! 4. stop when the update moves less than `translation_tolerance_m` and rotates less than
//!    `rotation_tolerance_rad`, or after `max_iterations`.
//!
//! Errors (never panics): empty input, missing or mismatched normals, non-finite points,
//! too few correspondences, and a degenerate problem (all points collinear, or a
//! point-to-plane system that does not constrain all six degrees of freedom: a plain
//! plane, for instance).
//!
//! Frames: a transform named `a_from_b` maps points given in frame b into frame a.
//! Global registration (a guess inside ICP's basin from the part alone) is in [`global`].

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::{
    Isometry3, Matrix3, Matrix6, Point2, Point3, Rotation3, Translation3, UnitQuaternion, Vector3,
    Vector6,
};
use serde::{Deserialize, Serialize};

/// What went wrong in a registration.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum IcpError {
    /// The source or the target cloud has no points.
    #[error("the {0} cloud is empty")]
    Empty(&'static str),
    /// A point or normal is NaN or infinite.
    #[error("the {0} cloud has a non-finite point or normal")]
    NonFinite(&'static str),
    /// Point-to-plane needs one unit normal per target point.
    #[error("point-to-plane needs target normals: {points} points but {normals} normals")]
    Normals {
        /// Target points.
        points: usize,
        /// Normals given.
        normals: usize,
    },
    /// Fewer inlier pairs than the solver needs.
    #[error("only {found} correspondences within range, at least {needed} needed")]
    TooFewCorrespondences {
        /// Pairs kept.
        found: usize,
        /// Pairs needed.
        needed: usize,
    },
    /// The pairs do not determine a rigid motion.
    #[error("degenerate registration: {0}")]
    Degenerate(String),
}

/// The error metric ICP minimises.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum IcpMethod {
    /// Sum of squared point distances; closed-form SVD update.
    PointToPoint,
    /// Sum of squared distances to the target's tangent planes; Gauss-Newton update.
    /// Converges in far fewer iterations on smooth surfaces; needs target normals.
    #[default]
    PointToPlane,
}

/// Tuning of [`icp`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IcpParams {
    /// The error metric.
    pub method: IcpMethod,
    /// Iteration cap.
    pub max_iterations: usize,
    /// Pairs farther apart than this are rejected, metres.
    pub max_correspondence_distance_m: f64,
    /// Fraction of the in-range pairs kept, closest first (1 = no trimming; 0.7-0.9 with
    /// outliers or partial overlap).
    pub trim_fraction: f64,
    /// Converged when an update translates less than this, metres...
    pub translation_tolerance_m: f64,
    /// ...and rotates less than this, radians.
    pub rotation_tolerance_rad: f64,
    /// Fewest pairs to solve with (at least 3 point-to-point, 6 point-to-plane).
    pub min_correspondences: usize,
}

impl Default for IcpParams {
    fn default() -> Self {
        Self {
            method: IcpMethod::PointToPlane,
            max_iterations: 60,
            max_correspondence_distance_m: 0.05,
            trim_fraction: 0.8,
            translation_tolerance_m: 1e-7,
            rotation_tolerance_rad: 1e-7,
            min_correspondences: 12,
        }
    }
}

/// Outcome of a registration.
#[derive(Clone, Debug, PartialEq)]
pub struct IcpResult {
    /// The refined transform, `target_from_source`.
    pub target_from_source: Isometry3<f64>,
    /// Root-mean-square distance of the kept pairs at the final estimate, metres (point
    /// distance for point-to-point, plane distance for point-to-plane).
    pub rmse_m: f64,
    /// Kept pairs over source points at the final estimate.
    pub inlier_fraction: f64,
    /// Iterations run.
    pub iterations: usize,
    /// Whether the update fell below the tolerances before the iteration cap.
    pub converged: bool,
}

/// A target cloud prepared for repeated nearest-neighbour queries.
#[derive(Debug)]
pub struct IcpTarget {
    points: Vec<Point3<f64>>,
    normals: Option<Vec<Vector3<f64>>>,
    tree: ImmutableKdTree<f64, 3>,
}

impl IcpTarget {
    /// Builds the k-d tree over `points`; `normals` (one unit normal per point) enable
    /// point-to-plane.
    pub fn new(
        points: Vec<Point3<f64>>,
        normals: Option<Vec<Vector3<f64>>>,
    ) -> Result<Self, IcpError> {
        if points.is_empty() {
            return Err(IcpError::Empty("target"));
        }
        if !points
            .iter()
            .all(|p| p.coords.iter().all(|c| c.is_finite()))
        {
            return Err(IcpError::NonFinite("target"));
        }
        if let Some(n) = &normals {
            if n.len() != points.len() {
                return Err(IcpError::Normals {
                    points: points.len(),
                    normals: n.len(),
                });
            }
            if !n.iter().all(|v| v.iter().all(|c| c.is_finite())) {
                return Err(IcpError::NonFinite("target"));
            }
        }
        let coords: Vec<[f64; 3]> = points.iter().map(|p| [p.x, p.y, p.z]).collect();
        let tree = ImmutableKdTree::new_from_slice(&coords);
        Ok(Self {
            points,
            normals,
            tree,
        })
    }

    /// A target with normals estimated from its own points ([`estimate_normals`]).
    pub fn with_estimated_normals(
        points: Vec<Point3<f64>>,
        neighbours: usize,
        viewpoint: &Point3<f64>,
    ) -> Result<Self, IcpError> {
        let bare = Self::new(points, None)?;
        let normals = bare.estimate_normals(neighbours, viewpoint);
        Self::new(bare.points, Some(normals))
    }

    /// The target points.
    pub fn points(&self) -> &[Point3<f64>] {
        &self.points
    }

    /// The target normals, if any.
    pub fn normals(&self) -> Option<&[Vector3<f64>]> {
        self.normals.as_deref()
    }

    /// Index of and squared distance to the target point nearest `p`.
    pub fn nearest(&self, p: &Point3<f64>) -> (usize, f64) {
        let nn = self.tree.nearest_one::<SquaredEuclidean>(&[p.x, p.y, p.z]);
        (nn.item as usize, nn.distance)
    }

    /// Unit normals by PCA of each point's `neighbours` nearest points (the eigenvector of
    /// the smallest covariance eigenvalue), each turned to face `viewpoint` (the camera).
    pub fn estimate_normals(
        &self,
        neighbours: usize,
        viewpoint: &Point3<f64>,
    ) -> Vec<Vector3<f64>> {
        let k =
            std::num::NonZero::new(neighbours.max(3)).unwrap_or(std::num::NonZero::<usize>::MIN);
        self.points
            .iter()
            .map(|p| {
                let nn = self.tree.nearest_n::<SquaredEuclidean>(&[p.x, p.y, p.z], k);
                let n = nn.len().max(1) as f64;
                let mean = nn.iter().fold(Vector3::zeros(), |a, q| {
                    a + self.points[q.item as usize].coords
                }) / n;
                let cov = nn.iter().fold(Matrix3::zeros(), |a, q| {
                    let d = self.points[q.item as usize].coords - mean;
                    a + d * d.transpose()
                });
                let eig = cov.symmetric_eigen();
                let (imin, _) =
                    eig.eigenvalues
                        .iter()
                        .enumerate()
                        .fold(
                            (0, f64::INFINITY),
                            |best, (i, v)| if *v < best.1 { (i, *v) } else { best },
                        );
                let mut normal: Vector3<f64> = eig.eigenvectors.column(imin).into_owned();
                if normal.dot(&(viewpoint - p)) < 0.0 {
                    normal = -normal;
                }
                normal.try_normalize(1e-12).unwrap_or_else(Vector3::z)
            })
            .collect()
    }
}

/// One kept pair: source index, target index, squared distance.
type Pair = (usize, usize, f64);

/// Registers `source` to `target` starting from `initial` (`target_from_source`).
pub fn icp(
    source: &[Point3<f64>],
    target: &IcpTarget,
    initial: &Isometry3<f64>,
    params: &IcpParams,
) -> Result<IcpResult, IcpError> {
    if source.is_empty() {
        return Err(IcpError::Empty("source"));
    }
    if !source
        .iter()
        .all(|p| p.coords.iter().all(|c| c.is_finite()))
    {
        return Err(IcpError::NonFinite("source"));
    }
    let normals = match params.method {
        IcpMethod::PointToPoint => None,
        IcpMethod::PointToPlane => Some(target.normals.as_deref().ok_or(IcpError::Normals {
            points: target.points.len(),
            normals: 0,
        })?),
    };
    let needed = params.min_correspondences.max(match params.method {
        IcpMethod::PointToPoint => 3,
        IcpMethod::PointToPlane => 6,
    });
    let max_d2 = params.max_correspondence_distance_m.powi(2);
    let mut estimate = *initial;
    let mut pairs: Vec<Pair> = Vec::with_capacity(source.len());
    let mut iterations = 0;
    let mut converged = false;
    while iterations < params.max_iterations {
        correspond(
            source,
            target,
            &estimate,
            max_d2,
            params.trim_fraction,
            &mut pairs,
        );
        if pairs.len() < needed {
            return Err(IcpError::TooFewCorrespondences {
                found: pairs.len(),
                needed,
            });
        }
        let update = match normals {
            None => point_to_point_step(source, target, &estimate, &pairs)?,
            Some(n) => point_to_plane_step(source, target, n, &estimate, &pairs)?,
        };
        estimate = update * estimate;
        iterations += 1;
        if update.translation.vector.norm() < params.translation_tolerance_m
            && update.rotation.angle() < params.rotation_tolerance_rad
        {
            converged = true;
            break;
        }
    }
    correspond(
        source,
        target,
        &estimate,
        max_d2,
        params.trim_fraction,
        &mut pairs,
    );
    let sum_sq: f64 = pairs
        .iter()
        .map(|&(i, j, d2)| match normals {
            None => d2,
            Some(n) => ((estimate * source[i]) - target.points[j])
                .dot(&n[j])
                .powi(2),
        })
        .sum();
    let rmse_m = if pairs.is_empty() {
        f64::INFINITY
    } else {
        (sum_sq / pairs.len() as f64).sqrt()
    };
    Ok(IcpResult {
        target_from_source: estimate,
        rmse_m,
        inlier_fraction: pairs.len() as f64 / source.len() as f64,
        iterations,
        converged,
    })
}

/// Nearest-neighbour pairs within `max_d2`, trimmed to the closest `trim` fraction.
fn correspond(
    source: &[Point3<f64>],
    target: &IcpTarget,
    estimate: &Isometry3<f64>,
    max_d2: f64,
    trim: f64,
    pairs: &mut Vec<Pair>,
) {
    pairs.clear();
    for (i, p) in source.iter().enumerate() {
        let (j, d2) = target.nearest(&(estimate * p));
        if d2 <= max_d2 {
            pairs.push((i, j, d2));
        }
    }
    let keep = ((pairs.len() as f64 * trim.clamp(0.0, 1.0)).ceil() as usize).min(pairs.len());
    if keep < pairs.len() {
        pairs.select_nth_unstable_by(keep, |a, b| a.2.total_cmp(&b.2));
        pairs.truncate(keep);
    }
}

/// The closed-form rigid motion (applied after `estimate`) that best maps the moved source
/// points of `pairs` onto their targets.
fn point_to_point_step(
    source: &[Point3<f64>],
    target: &IcpTarget,
    estimate: &Isometry3<f64>,
    pairs: &[Pair],
) -> Result<Isometry3<f64>, IcpError> {
    let n = pairs.len() as f64;
    let (mut ps, mut qs) = (Vector3::zeros(), Vector3::zeros());
    for &(i, j, _) in pairs {
        ps += (estimate * source[i]).coords;
        qs += target.points[j].coords;
    }
    let (pm, qm) = (ps / n, qs / n);
    let mut h = Matrix3::zeros();
    for &(i, j, _) in pairs {
        let p = (estimate * source[i]).coords - pm;
        let q = target.points[j].coords - qm;
        h += p * q.transpose();
    }
    let svd = h.svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return Err(IcpError::Degenerate("SVD failed".into()));
    };
    let s = svd.singular_values;
    let smax = s.max();
    let mut sorted = [s[0], s[1], s[2]];
    sorted.sort_by(|a, b| b.total_cmp(a));
    if smax.is_nan() || smax <= 0.0 || sorted[1] <= 1e-12 * smax {
        return Err(IcpError::Degenerate(
            "the corresponding points are (nearly) collinear".into(),
        ));
    }
    let v = v_t.transpose();
    let d = (v * u.transpose()).determinant().signum();
    let r = v * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * u.transpose();
    let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    let t = qm - rotation * pm;
    Ok(Isometry3::from_parts(Translation3::from(t), rotation))
}

/// One Gauss-Newton step of point-to-plane ICP around `estimate`.
fn point_to_plane_step(
    source: &[Point3<f64>],
    target: &IcpTarget,
    normals: &[Vector3<f64>],
    estimate: &Isometry3<f64>,
    pairs: &[Pair],
) -> Result<Isometry3<f64>, IcpError> {
    // Residual r = (p + w x p + t - q) . n; Jacobian [p x n; n] in (w, t).
    let mut jtj = Matrix6::zeros();
    let mut jtr = Vector6::zeros();
    // Linearise about the pairs' centroid so rotation and translation decouple (better
    // conditioning far from the origin); the update is re-expressed at the end.
    let c = pairs.iter().fold(Vector3::zeros(), |a, &(i, _, _)| {
        a + (estimate * source[i]).coords
    }) / pairs.len() as f64;
    for &(i, j, _) in pairs {
        let p = (estimate * source[i]).coords - c;
        let q = target.points[j].coords - c;
        let n = normals[j];
        let r = (p - q).dot(&n);
        let pxn = p.cross(&n);
        let jrow = Vector6::new(pxn.x, pxn.y, pxn.z, n.x, n.y, n.z);
        jtj += jrow * jrow.transpose();
        jtr += jrow * r;
    }
    let eig = jtj.symmetric_eigen();
    let (lo, hi) = eig
        .eigenvalues
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(lo, hi), v| {
            (lo.min(*v), hi.max(*v))
        });
    if hi.is_nan() || hi <= 0.0 || lo <= 1e-10 * hi {
        return Err(IcpError::Degenerate(
            "the target's normals do not constrain all six degrees of freedom".into(),
        ));
    }
    let Some(chol) = jtj.cholesky() else {
        return Err(IcpError::Degenerate(
            "singular point-to-plane system".into(),
        ));
    };
    let x = chol.solve(&(-jtr));
    let w = Vector3::new(x[0], x[1], x[2]);
    let t = Vector3::new(x[3], x[4], x[5]);
    // Rotation about the centroid c, then translation: p' = R (p - c) + c + t.
    let rotation = UnitQuaternion::from_scaled_axis(w);
    let translation = c + t - rotation * c;
    Ok(Isometry3::from_parts(
        Translation3::from(translation),
        rotation,
    ))
}

/// Hole frames of a registered model: each CAD `model_from_hole`, mapped by the
/// registration's `scene_from_model` (the [`IcpResult::target_from_source`] when the CAD
/// cloud was the source and the scene the target; its inverse the other way round).
pub fn hole_frames_from_registration(
    scene_from_model: &Isometry3<f64>,
    model_from_holes: &[Isometry3<f64>],
) -> Vec<Isometry3<f64>> {
    model_from_holes
        .iter()
        .map(|h| scene_from_model * h)
        .collect()
}

/// Tuning of [`refine_hole_centre`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RimParams {
    /// Radius of the hole's opening on the surface (chamfer included), metres.
    pub hole_radius_m: f64,
    /// How far from the estimate the true centre may be, metres.
    pub search_radius_m: f64,
    /// Points within this distance of the estimated surface plane count as surface, metres.
    pub plane_tolerance_m: f64,
    /// Grid step of the empty-circle search, metres.
    pub grid_step_m: f64,
    /// Fewest rim points for a circle fit.
    pub min_rim_points: usize,
}

impl Default for RimParams {
    fn default() -> Self {
        Self {
            hole_radius_m: 0.006,
            search_radius_m: 0.006,
            plane_tolerance_m: 0.0015,
            grid_step_m: 0.0002,
            min_rim_points: 12,
        }
    }
}

/// A refined hole centre.
#[derive(Clone, Debug, PartialEq)]
pub struct RimFit {
    /// The refined `scene_from_hole` (the estimate's orientation, a new origin: the fitted
    /// centre, at the surface's measured height along the estimated axis).
    pub scene_from_hole: Isometry3<f64>,
    /// Fitted rim radius, metres.
    pub radius_m: f64,
    /// Rim points used.
    pub rim_points: usize,
    /// RMS radial residual of the rim points, metres.
    pub rms_m: f64,
}

/// Refines a hole's centre from the scene cloud around its opening. In the estimated hole
/// frame, the surface points near the plane z = 0 leave an empty disc where the hole is;
/// the centre of the largest empty circle near the estimate (a grid search) locates it,
/// then an algebraic circle fit (Kasa) to the rim points (those within `hole_radius_m +
/// 3 grid steps` of that centre, plus the point spacing) refines it. The surface points clear
/// of the rim give the entry's height along the axis (their median). Returns `None` when
/// there are too few points (no hole seen).
pub fn refine_hole_centre(
    scene: &[Point3<f64>],
    scene_from_hole: &Isometry3<f64>,
    params: &RimParams,
) -> Option<RimFit> {
    let hole_from_scene = scene_from_hole.inverse();
    let reach = params.search_radius_m + 2.0 * params.hole_radius_m;
    let surface: Vec<Point3<f64>> = scene
        .iter()
        .map(|p| hole_from_scene * p)
        .filter(|p| p.z.abs() <= params.plane_tolerance_m && p.xy().coords.norm() <= reach)
        .collect();
    let local: Vec<Point2<f64>> = surface.iter().map(|p| Point2::new(p.x, p.y)).collect();
    if local.len() < params.min_rim_points {
        return None;
    }
    let coords: Vec<[f64; 2]> = local.iter().map(|p| [p.x, p.y]).collect();
    let tree: ImmutableKdTree<f64, 2> = ImmutableKdTree::new_from_slice(&coords);
    let step = params.grid_step_m.max(1e-5);
    let n = (params.search_radius_m / step).ceil() as i64;
    let mut best = (f64::NEG_INFINITY, Point2::origin());
    for i in -n..=n {
        for j in -n..=n {
            let c = Point2::new(i as f64 * step, j as f64 * step);
            if c.coords.norm() > params.search_radius_m {
                continue;
            }
            let d2 = tree.nearest_one::<SquaredEuclidean>(&[c.x, c.y]).distance;
            if d2 > best.0 {
                best = (d2, c);
            }
        }
    }
    let empty_radius = best.0.max(0.0).sqrt();
    let centre = best.1;
    // Rim: the points bordering the empty circle.
    let band = empty_radius + 0.25 * params.hole_radius_m;
    let rim: Vec<Point2<f64>> = local
        .iter()
        .filter(|p| (*p - centre).norm() <= band)
        .copied()
        .collect();
    if rim.len() < params.min_rim_points {
        return None;
    }
    // Kasa: x^2 + y^2 = 2 a x + 2 b y + c, least squares.
    let mut ata = Matrix3::zeros();
    let mut atb = Vector3::zeros();
    for p in &rim {
        let d = p - centre;
        let row = Vector3::new(2.0 * d.x, 2.0 * d.y, 1.0);
        ata += row * row.transpose();
        atb += row * d.norm_squared();
    }
    let sol = ata.cholesky()?.solve(&atb);
    let fitted = centre + nalgebra::Vector2::new(sol.x, sol.y);
    let radius_sq = sol.z + sol.x * sol.x + sol.y * sol.y;
    if radius_sq.is_nan()
        || radius_sq <= 0.0
        || (fitted.coords.norm() > params.search_radius_m + params.hole_radius_m)
    {
        return None;
    }
    let radius_m = radius_sq.sqrt();
    let rms_m = (rim
        .iter()
        .map(|p| ((p - fitted).norm() - radius_m).powi(2))
        .sum::<f64>()
        / rim.len() as f64)
        .sqrt();
    // The surface's height: the median along the estimated normal of the surface points
    // clear of the rim (past the fitted radius by a quarter of the hole radius, off the
    // chamfer), so an error of the estimate along its axis does not carry into the
    // insertion depth.
    let clear = radius_m + 0.25 * params.hole_radius_m;
    let mut heights: Vec<f64> = surface
        .iter()
        .filter(|p| (Point2::new(p.x, p.y) - fitted).norm() > clear)
        .map(|p| p.z)
        .collect();
    let height_m = if heights.len() >= params.min_rim_points {
        heights.sort_by(f64::total_cmp);
        heights[heights.len() / 2]
    } else {
        0.0
    };
    let offset = Vector3::new(fitted.x, fitted.y, height_m);
    Some(RimFit {
        scene_from_hole: scene_from_hole * Translation3::from(offset),
        radius_m,
        rim_points: rim.len(),
        rms_m,
    })
}

pub mod global;
pub mod holes;

#[cfg(test)]
mod tests;
