//! Plane-to-plane homographies: estimation, application, the analytic ground homography.
//!
//! A [`Homography`] maps points of a source plane to a destination plane in homogeneous
//! coordinates, `[u v w]^T = H [x y 1]^T`, then `(u/w, v/w)` (IRDC-Net Eq. 10-11,
//! Binary-SegNet Eq. 13). For a ground homography the source is the ground plane z = 0 in
//! metres (world or robot base frame) and the destination is the image in pixels.
//!
//! - [`analytic_ground_homography`]: H = K [r1 r2 t] from the pinhole model (IRDC-Net Eq. 7-10:
//!   with Z = 0 the third column of the extrinsic matrix drops out). Its `w` is the camera-frame
//!   depth of the ground point, so `w > 0` means "in front of the camera".
//! - [`Homography::estimate`]: the normalised direct linear transform (Hartley and Zisserman,
//!   Multiple View Geometry, Alg. 4.2) from four or more correspondences: each pair gives two
//!   rows of `A h = 0`; `h` is the right singular vector of the smallest singular value, after
//!   translating each point set to its centroid and scaling it to mean distance sqrt(2).
//! - [`Homography::refine`]: Levenberg-Marquardt on the destination-plane reprojection error
//!   (the maximum-likelihood estimate under Gaussian pixel noise), starting from the DLT.
//!
//! Estimated homographies have unit Frobenius norm and the sign that makes `w > 0` at the
//! source points, so for a ground homography estimated from visible points "in front" keeps
//! its meaning. The inverse of a ground homography (pixel -> ground) has `w > 0` exactly for
//! pixels whose ray meets the ground in front of the camera (below the horizon).

use nalgebra::{DMatrix, Isometry3, Matrix3, Point2, SMatrix, SVector, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::{PerceptionError, Result};

/// A 3x3 projective map between two planes.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Homography {
    /// The matrix H, applied to column vectors `[x, y, 1]`.
    pub matrix: Matrix3<f64>,
}

/// Distances between mapped source points and their destination points.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReprojectionError {
    /// Root mean square distance, in destination units (pixels for ground -> image).
    pub rms: f64,
    /// Largest distance, in destination units; infinite if a point maps to infinity.
    pub max: f64,
}

/// Iterations [`Homography::refine`] is typically given; it converges in 3-10.
pub const DEFAULT_REFINE_ITERATIONS: usize = 30;

impl Homography {
    /// The identity map.
    pub fn identity() -> Self {
        Self {
            matrix: Matrix3::identity(),
        }
    }

    /// Wraps a matrix, checking that it is finite and invertible.
    pub fn from_matrix(matrix: Matrix3<f64>) -> Result<Self> {
        if !matrix.iter().all(|c| c.is_finite()) {
            return Err(PerceptionError::NonFinite("homography matrix".into()));
        }
        let scale = matrix.norm();
        if scale == 0.0 || (matrix.determinant() / scale.powi(3)).abs() < 1e-14 {
            return Err(PerceptionError::Degenerate(format!(
                "homography matrix {matrix} is singular"
            )));
        }
        Ok(Self { matrix })
    }

    /// The homogeneous image `H [x y 1]^T` of `p`.
    pub fn apply_homogeneous(&self, p: &Point2<f64>) -> Vector3<f64> {
        self.matrix * Vector3::new(p.x, p.y, 1.0)
    }

    /// `p` mapped to the destination plane; `None` where it maps to infinity (w = 0).
    pub fn apply(&self, p: &Point2<f64>) -> Option<Point2<f64>> {
        let q = self.apply_homogeneous(p);
        (q.z.abs() > 1e-14 * q.norm()).then(|| Point2::new(q.x / q.z, q.y / q.z))
    }

    /// Like [`Homography::apply`], but `None` unless w > 0: for a ground homography, only
    /// ground points in front of the camera (and, for its inverse, only pixels below the
    /// horizon).
    pub fn apply_in_front(&self, p: &Point2<f64>) -> Option<Point2<f64>> {
        let q = self.apply_homogeneous(p);
        (q.z > 1e-14 * q.norm()).then(|| Point2::new(q.x / q.z, q.y / q.z))
    }

    /// The inverse map (destination -> source), keeping the sign convention above.
    pub fn inverse(&self) -> Result<Self> {
        let inv = self.matrix.try_inverse().ok_or_else(|| {
            PerceptionError::Degenerate(format!("homography {} is singular", self.matrix))
        })?;
        Self::from_matrix(inv)
    }

    /// The same map scaled to unit Frobenius norm (the sign is kept).
    pub fn normalized(&self) -> Self {
        let n = self.matrix.norm();
        Self {
            matrix: if n > 0.0 {
                self.matrix / n
            } else {
                self.matrix
            },
        }
    }

    /// The map `self` after `first`: `(self o first)(p) = self(first(p))`.
    pub fn after(&self, first: &Homography) -> Self {
        Self {
            matrix: self.matrix * first.matrix,
        }
    }

    /// Normalised DLT estimate of the homography taking each `src[i]` to `dst[i]`.
    ///
    /// Needs at least four pairs, no three of them collinear in a way that leaves the
    /// system rank-deficient; exact correspondences are recovered to round-off.
    pub fn estimate(src: &[Point2<f64>], dst: &[Point2<f64>]) -> Result<Self> {
        check_correspondences(src, dst)?;
        let t_src = normalizing_transform(src, "source")?;
        let t_dst = normalizing_transform(dst, "destination")?;
        let rows = (2 * src.len()).max(9);
        let mut a = DMatrix::<f64>::zeros(rows, 9);
        for (i, (s, d)) in src.iter().zip(dst).enumerate() {
            let s = t_src * Vector3::new(s.x, s.y, 1.0);
            let d = t_dst * Vector3::new(d.x, d.y, 1.0);
            let (x, y, u, v) = (s.x, s.y, d.x, d.y);
            let r0 = [-x, -y, -1.0, 0.0, 0.0, 0.0, u * x, u * y, u];
            let r1 = [0.0, 0.0, 0.0, -x, -y, -1.0, v * x, v * y, v];
            for c in 0..9 {
                a[(2 * i, c)] = r0[c];
                a[(2 * i + 1, c)] = r1[c];
            }
        }
        let svd = a.svd(false, true);
        let v_t = svd
            .v_t
            .ok_or_else(|| PerceptionError::Degenerate("DLT: SVD did not converge".into()))?;
        let mut order: Vec<usize> = (0..svd.singular_values.len()).collect();
        order.sort_by(|&i, &j| svd.singular_values[i].total_cmp(&svd.singular_values[j]));
        let (smallest, second) = (order[0], order[1]);
        let largest = svd.singular_values[order[order.len() - 1]];
        if svd.singular_values[second] <= 1e-10 * largest {
            return Err(PerceptionError::Degenerate(
                "DLT: correspondences leave more than one solution (collinear points?)".into(),
            ));
        }
        let h = v_t.row(smallest);
        let hn = Matrix3::new(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8]);
        let t_dst_inv = t_dst
            .try_inverse()
            .ok_or_else(|| PerceptionError::Degenerate("DLT: destination scale".into()))?;
        let estimate = Self::from_matrix(t_dst_inv * hn * t_src)?;
        Ok(estimate.with_front_sign(src))
    }

    /// Levenberg-Marquardt refinement of `self` minimising the sum of squared destination
    /// distances `|H(src[i]) - dst[i]|^2`, for at most `max_iterations` steps. Never returns
    /// a map with a larger error than `self`.
    pub fn refine(
        &self,
        src: &[Point2<f64>],
        dst: &[Point2<f64>],
        max_iterations: usize,
    ) -> Result<Self> {
        check_correspondences(src, dst)?;
        let t_src = normalizing_transform(src, "source")?;
        let t_dst = normalizing_transform(dst, "destination")?;
        let (Some(t_src_inv), Some(t_dst_inv)) = (t_src.try_inverse(), t_dst.try_inverse()) else {
            return Err(PerceptionError::Degenerate("refine: point scale".into()));
        };
        // Work in normalised coordinates: well conditioned, and the isotropic scaling of
        // the destination only multiplies the cost by a constant.
        let ns: Vec<Vector3<f64>> = src.iter().map(|p| t_src * p.to_homogeneous()).collect();
        let nd: Vec<Vector3<f64>> = dst.iter().map(|p| t_dst * p.to_homogeneous()).collect();
        let mut h = matrix_to_vec(&(t_dst * self.matrix * t_src_inv));
        h /= h.norm();
        let mut cost = lm_cost(&h, &ns, &nd);
        if !cost.is_finite() {
            return Err(PerceptionError::Degenerate(
                "refine: the starting homography maps a point to infinity".into(),
            ));
        }
        let mut lambda = 1e-3;
        for _ in 0..max_iterations {
            let (jtj, jtr) = lm_normal_equations(&h, &ns, &nd);
            let mut improved = false;
            while lambda < 1e12 {
                let mut a = jtj;
                for i in 0..9 {
                    a[(i, i)] += lambda * (jtj[(i, i)] + 1e-12);
                }
                let Some(step) = a.cholesky().map(|c| c.solve(&(-jtr))) else {
                    lambda *= 10.0;
                    continue;
                };
                let candidate = (h + step).normalize();
                let new_cost = lm_cost(&candidate, &ns, &nd);
                if new_cost.is_finite() && new_cost < cost {
                    let converged = cost - new_cost <= 1e-15 * cost.max(1e-300);
                    h = candidate;
                    cost = new_cost;
                    lambda = (lambda * 0.1).max(1e-12);
                    improved = !converged;
                    break;
                }
                lambda *= 10.0;
            }
            if !improved {
                break;
            }
        }
        let refined = Self::from_matrix(t_dst_inv * vec_to_matrix(&h) * t_src)?;
        Ok(refined.normalized().with_front_sign(src))
    }

    /// RMS and largest distance between `H(src[i])` and `dst[i]`.
    pub fn reprojection_error(
        &self,
        src: &[Point2<f64>],
        dst: &[Point2<f64>],
    ) -> Result<ReprojectionError> {
        if src.len() != dst.len() || src.is_empty() {
            return Err(PerceptionError::TooFewCorrespondences {
                got: src.len().min(dst.len()),
                need: 1,
                detail: format!("{} source vs {} destination points", src.len(), dst.len()),
            });
        }
        let (mut sum_sq, mut max) = (0.0f64, 0.0f64);
        for (s, d) in src.iter().zip(dst) {
            let e = self.apply(s).map_or(f64::INFINITY, |p| (p - d).norm());
            sum_sq += e * e;
            max = max.max(e);
        }
        Ok(ReprojectionError {
            rms: (sum_sq / src.len() as f64).sqrt(),
            max,
        })
    }

    /// Unit-norm copy whose `w` is positive on average over `src`.
    fn with_front_sign(&self, src: &[Point2<f64>]) -> Self {
        let n = self.normalized();
        let w_sum: f64 = src.iter().map(|p| n.apply_homogeneous(p).z).sum();
        if w_sum < 0.0 {
            Self { matrix: -n.matrix }
        } else {
            n
        }
    }
}

/// The homography taking ground-plane points (x, y, 0) to pixels: H = K [r1 r2 t], where
/// `camera_from_ground` = [R | t] (IRDC-Net Eq. 9-10). Pass `world_from_camera.inverse()`
/// for the world floor, or `base_from_camera.inverse()` for a robot-centred ground.
///
/// The resulting `w` equals the camera-frame depth z of the ground point. Fails if the
/// camera centre lies in the ground plane (the map is then singular).
pub fn analytic_ground_homography(
    k: &Matrix3<f64>,
    camera_from_ground: &Isometry3<f64>,
) -> Result<Homography> {
    let r = camera_from_ground.rotation.to_rotation_matrix();
    let t = camera_from_ground.translation.vector;
    let columns = Matrix3::from_columns(&[
        r.matrix().column(0).into_owned(),
        r.matrix().column(1).into_owned(),
        t,
    ]);
    Homography::from_matrix(k * columns)
}

fn check_correspondences(src: &[Point2<f64>], dst: &[Point2<f64>]) -> Result<()> {
    if src.len() != dst.len() || src.len() < 4 {
        return Err(PerceptionError::TooFewCorrespondences {
            got: src.len().min(dst.len()),
            need: 4,
            detail: format!("{} source vs {} destination points", src.len(), dst.len()),
        });
    }
    let finite = |p: &Point2<f64>| p.x.is_finite() && p.y.is_finite();
    if !src.iter().chain(dst).all(finite) {
        return Err(PerceptionError::NonFinite("correspondence points".into()));
    }
    Ok(())
}

/// Hartley normalisation: centroid to the origin, mean distance to sqrt(2).
fn normalizing_transform(points: &[Point2<f64>], which: &str) -> Result<Matrix3<f64>> {
    let n = points.len() as f64;
    let centroid = points
        .iter()
        .fold(Vector3::zeros(), |acc, p| acc + p.to_homogeneous())
        / n;
    let mean_dist = points
        .iter()
        .map(|p| ((p.x - centroid.x).powi(2) + (p.y - centroid.y).powi(2)).sqrt())
        .sum::<f64>()
        / n;
    let extent = centroid.x.abs().max(centroid.y.abs()).max(1.0);
    if mean_dist <= 1e-12 * extent {
        return Err(PerceptionError::Degenerate(format!(
            "all {which} points coincide"
        )));
    }
    let s = std::f64::consts::SQRT_2 / mean_dist;
    Ok(Matrix3::new(
        s,
        0.0,
        -s * centroid.x,
        0.0,
        s,
        -s * centroid.y,
        0.0,
        0.0,
        1.0,
    ))
}

fn matrix_to_vec(m: &Matrix3<f64>) -> SVector<f64, 9> {
    SVector::<f64, 9>::from_row_slice(&[
        m[(0, 0)],
        m[(0, 1)],
        m[(0, 2)],
        m[(1, 0)],
        m[(1, 1)],
        m[(1, 2)],
        m[(2, 0)],
        m[(2, 1)],
        m[(2, 2)],
    ])
}

fn vec_to_matrix(h: &SVector<f64, 9>) -> Matrix3<f64> {
    Matrix3::new(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8])
}

/// Sum of squared distances in the normalised destination plane.
fn lm_cost(h: &SVector<f64, 9>, src: &[Vector3<f64>], dst: &[Vector3<f64>]) -> f64 {
    let m = vec_to_matrix(h);
    src.iter()
        .zip(dst)
        .map(|(s, d)| {
            let q = m * s;
            (q.x / q.z - d.x).powi(2) + (q.y / q.z - d.y).powi(2)
        })
        .sum()
}

/// J^T J and J^T r of the residuals `H(s) - d` with respect to the nine entries of H.
fn lm_normal_equations(
    h: &SVector<f64, 9>,
    src: &[Vector3<f64>],
    dst: &[Vector3<f64>],
) -> (SMatrix<f64, 9, 9>, SVector<f64, 9>) {
    let m = vec_to_matrix(h);
    let mut jtj = SMatrix::<f64, 9, 9>::zeros();
    let mut jtr = SVector::<f64, 9>::zeros();
    for (s, d) in src.iter().zip(dst) {
        let q = m * s;
        let (u, v) = (q.x / q.z, q.y / q.z);
        let inv_w = 1.0 / q.z;
        let mut ju = SVector::<f64, 9>::zeros();
        let mut jv = SVector::<f64, 9>::zeros();
        for c in 0..3 {
            ju[c] = s[c] * inv_w;
            ju[6 + c] = -u * s[c] * inv_w;
            jv[3 + c] = s[c] * inv_w;
            jv[6 + c] = -v * s[c] * inv_w;
        }
        jtj += ju * ju.transpose() + jv * jv.transpose();
        jtr += ju * (u - d.x) + jv * (v - d.y);
    }
    (jtj, jtr)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::{floor_camera, robot_camera, uniform};
    use nalgebra::{Point3, Vector2};

    /// Ground points on a jittered grid in front of the robot camera.
    fn ground_grid(n: usize, seed: &mut u64) -> Vec<Point2<f64>> {
        (0..n)
            .map(|_| Point2::new(0.6 + 2.0 * uniform(seed), -0.8 + 1.6 * uniform(seed)))
            .collect()
    }

    fn map_all(h: &Homography, pts: &[Point2<f64>]) -> Vec<Point2<f64>> {
        pts.iter().map(|p| h.apply(p).expect("finite")).collect()
    }

    /// Largest relative difference between two homographies up to scale.
    fn matrix_distance(a: &Homography, b: &Homography) -> f64 {
        let (a, b) = (a.normalized().matrix, b.normalized().matrix);
        (a - b).norm().min((a + b).norm())
    }

    #[test]
    fn analytic_homography_matches_the_pinhole_projection() {
        let (k, world_from_camera, h) = robot_camera(160, 120);
        let camera_from_world = world_from_camera.inverse();
        let mut seed = 1;
        for g in ground_grid(50, &mut seed) {
            let p_cam = camera_from_world * Point3::new(g.x, g.y, 0.0);
            let projected = k.project(&p_cam).expect("in front");
            let via_h = h.apply(&g).expect("finite");
            assert!((projected - via_h).norm() < 1e-10);
            // w is the camera-frame depth.
            assert!((h.apply_homogeneous(&g).z - p_cam.z).abs() < 1e-12);
        }
        // A ground point behind the camera is rejected, and the image centre row above the
        // horizon has no ground point in front.
        assert!(h.apply_in_front(&Point2::new(-1.0, 0.0)).is_none());
        let inv = h.inverse().expect("invertible");
        assert!(
            inv.apply_in_front(&Point2::new(80.0, 0.5)).is_some(),
            "pitched 0.5 rad down"
        );
        let level = floor_camera(Vector3::new(0.0, 0.0, 0.5), 0.0, 0.0);
        let h_level = analytic_ground_homography(&k.k_matrix(), &level.inverse()).expect("ok");
        let inv_level = h_level.inverse().expect("ok");
        assert!(
            inv_level.apply_in_front(&Point2::new(80.0, 30.0)).is_none(),
            "above horizon"
        );
        assert!(
            inv_level.apply_in_front(&Point2::new(80.0, 90.0)).is_some(),
            "below horizon"
        );
        // A camera in the ground plane has no homography.
        let in_plane = floor_camera(Vector3::zeros(), 0.0, 0.3);
        assert!(analytic_ground_homography(&k.k_matrix(), &in_plane.inverse()).is_err());
    }

    #[test]
    fn dlt_recovers_a_known_homography_from_exact_points() {
        let (_, _, truth) = robot_camera(160, 120);
        let mut seed = 2;
        for n in [4, 5, 12, 100] {
            let src = ground_grid(n, &mut seed);
            let dst = map_all(&truth, &src);
            let est = Homography::estimate(&src, &dst).expect("well posed");
            assert!(matrix_distance(&est, &truth) < 1e-9, "n = {n}");
            let err = est.reprojection_error(&src, &dst).expect("sized");
            assert!(err.max < 1e-9, "n = {n}: {err:?}");
            // The estimate keeps "w > 0 in front".
            assert!(src.iter().all(|p| est.apply_in_front(p).is_some()));
            let refined = est
                .refine(&src, &dst, DEFAULT_REFINE_ITERATIONS)
                .expect("ok");
            assert!(matrix_distance(&refined, &truth) < 1e-9);
        }
    }

    #[test]
    fn dlt_and_refinement_tolerate_pixel_noise() {
        let (_, _, truth) = robot_camera(320, 240);
        let mut seed = 3;
        let src = ground_grid(60, &mut seed);
        let sigma = 0.5;
        let dst: Vec<Point2<f64>> = map_all(&truth, &src)
            .into_iter()
            .map(|p| {
                p + Vector2::new(uniform(&mut seed) - 0.5, uniform(&mut seed) - 0.5) * 2.0 * sigma
            })
            .collect();
        let dlt = Homography::estimate(&src, &dst).expect("well posed");
        let refined = dlt
            .refine(&src, &dst, DEFAULT_REFINE_ITERATIONS)
            .expect("ok");
        let e_dlt = dlt.reprojection_error(&src, &dst).expect("sized");
        let e_ref = refined.reprojection_error(&src, &dst).expect("sized");
        assert!(
            e_ref.rms <= e_dlt.rms + 1e-12,
            "refinement never worsens: {e_ref:?} {e_dlt:?}"
        );
        // Uniform noise of half-width 0.5 px has RMS 0.29 px per axis, 0.41 px in 2-D.
        assert!(e_ref.rms < 0.5, "{e_ref:?}");
        // Against the truth the fit is far better than the noise.
        let clean = map_all(&truth, &src);
        let e_truth = refined.reprojection_error(&src, &clean).expect("sized");
        assert!(e_truth.max < 0.3, "{e_truth:?}");
    }

    #[test]
    fn degenerate_inputs_are_errors() {
        let sq = [
            Point2::new(0.0, 0.0),
            Point2::new(1.0, 0.0),
            Point2::new(1.0, 1.0),
            Point2::new(0.0, 1.0),
        ];
        assert!(matches!(
            Homography::estimate(&sq[..3], &sq[..3]),
            Err(PerceptionError::TooFewCorrespondences { .. })
        ));
        let line: Vec<Point2<f64>> = (0..6).map(|i| Point2::new(f64::from(i), 2.0)).collect();
        assert!(matches!(
            Homography::estimate(&line, &line),
            Err(PerceptionError::Degenerate(_))
        ));
        let mut bad = sq;
        bad[2].x = f64::NAN;
        assert!(matches!(
            Homography::estimate(&bad, &sq),
            Err(PerceptionError::NonFinite(_))
        ));
        assert!(Homography::from_matrix(Matrix3::zeros()).is_err());
        let id = Homography::estimate(&sq, &sq).expect("identity");
        assert!(matrix_distance(&id, &Homography::identity()) < 1e-12);
    }

    #[test]
    fn inverse_and_composition_round_trip() {
        let (_, _, h) = robot_camera(160, 120);
        let inv = h.inverse().expect("invertible");
        let mut seed = 4;
        for g in ground_grid(20, &mut seed) {
            let back = inv.apply(&h.apply(&g).expect("finite")).expect("finite");
            assert!((back - g).norm() < 1e-10);
        }
        let id = inv.after(&h);
        assert!(matrix_distance(&id, &Homography::identity()) < 1e-12);
    }
}
