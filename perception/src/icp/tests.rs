//! Tests of the parent module.

use super::*;
use crate::test_support::uniform;

/// The test plate: 0.30 x 0.20 x 0.03 m, top face z = 0, five holes of radius 5.5 mm.
const HOLES: [[f64; 2]; 5] = [
    [-0.10, 0.05],
    [-0.04, -0.05],
    [0.02, 0.04],
    [0.08, -0.03],
    [0.11, 0.06],
];
const HOLE_R: f64 = 0.0055;

/// Points and normals on the visible surface of the plate (top minus holes, sides) on a
/// grid of `step` shifted by `phase` (a fraction of a step).
fn plate(step: f64, phase: f64) -> (Vec<Point3<f64>>, Vec<Vector3<f64>>) {
    let (hx, hy, t) = (0.15, 0.10, 0.03);
    let mut pts = Vec::new();
    let mut nrm = Vec::new();
    let grid = |a: f64, b: f64| {
        let n = ((b - a) / step).floor() as usize;
        (0..n).map(move |i| a + (i as f64 + phase) * step)
    };
    for y in grid(-hy, hy) {
        for x in grid(-hx, hx) {
            if HOLES.iter().all(|h| (x - h[0]).hypot(y - h[1]) > HOLE_R) {
                pts.push(Point3::new(x, y, 0.0));
                nrm.push(Vector3::z());
            }
        }
    }
    for z in grid(-t, 0.0) {
        for x in grid(-hx, hx) {
            pts.push(Point3::new(x, -hy, z));
            nrm.push(-Vector3::y());
            pts.push(Point3::new(x, hy, z));
            nrm.push(Vector3::y());
        }
        for y in grid(-hy, hy) {
            pts.push(Point3::new(-hx, y, z));
            nrm.push(-Vector3::x());
            pts.push(Point3::new(hx, y, z));
            nrm.push(Vector3::x());
        }
    }
    (pts, nrm)
}

fn gaussian(seed: &mut u64) -> f64 {
    let u1 = uniform(seed).max(1e-300);
    let u2 = uniform(seed);
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// The model cloud moved by `truth`, with Gaussian noise and a fraction of uniform
/// outliers in the plate's bounding box (grown by 5 cm).
fn scene(
    truth: &Isometry3<f64>,
    noise_m: f64,
    outlier_fraction: f64,
    seed: u64,
) -> Vec<Point3<f64>> {
    let mut s = seed;
    let (model, _) = plate(0.003, 0.37);
    let mut out: Vec<Point3<f64>> = model
        .iter()
        .map(|p| {
            let n = Vector3::new(gaussian(&mut s), gaussian(&mut s), gaussian(&mut s));
            truth * p + n * noise_m
        })
        .collect();
    let outliers = (out.len() as f64 * outlier_fraction / (1.0 - outlier_fraction)) as usize;
    for _ in 0..outliers {
        let local = Point3::new(
            (uniform(&mut s) - 0.5) * 0.40,
            (uniform(&mut s) - 0.5) * 0.30,
            (uniform(&mut s) - 0.5) * 0.13 - 0.015,
        );
        out.push(truth * local);
    }
    out
}

/// Translation and rotation of `b a^-1`: how far `a` puts the model from where `b`
/// does, in the target (model) frame.
fn errors(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
    let d = b * a.inverse();
    (d.translation.vector.norm(), d.rotation.angle())
}

/// Model (CAD, target) from scene (source): the scene is the model moved by `truth`, so
/// the answer is `truth^-1`. The initial guess is 5 cm and 10 degrees off.
fn run(method: IcpMethod, noise_m: f64, outliers: f64) -> (IcpResult, f64, f64) {
    let (model, normals) = plate(0.002, 0.5);
    let target = IcpTarget::new(model, Some(normals)).expect("target");
    let truth = Isometry3::new(
        Vector3::new(0.42, -0.07, 0.05),
        Vector3::new(0.02, -0.03, 0.6),
    );
    let source = scene(&truth, noise_m, outliers, 7);
    let answer = truth.inverse();
    let perturb = Isometry3::new(
        Vector3::new(0.03, -0.03, 0.026),
        Vector3::new(0.3, 0.4, 1.0).normalize() * 10f64.to_radians(),
    );
    let initial = perturb * answer;
    let (t0, r0) = errors(&initial, &answer);
    assert!(
        (t0 - 0.05).abs() < 0.01 && (r0.to_degrees() - 10.0).abs() < 0.5,
        "{t0} {r0}"
    );
    let params = IcpParams {
        method,
        max_correspondence_distance_m: 0.08,
        trim_fraction: 0.75,
        max_iterations: 200,
        ..IcpParams::default()
    };
    let result = icp(&source, &target, &initial, &params).expect("icp");
    let (t, r) = errors(&result.target_from_source, &answer);
    eprintln!(
        "{method:?}: {:.3} mm {:.4} deg, rmse {:.3} mm, inliers {:.2}, {} iterations",
        t * 1e3,
        r.to_degrees(),
        result.rmse_m * 1e3,
        result.inlier_fraction,
        result.iterations
    );
    (result, t, r)
}

#[test]
fn point_to_plane_recovers_the_pose_through_noise_and_outliers() {
    let (result, t, r) = run(IcpMethod::PointToPlane, 0.0005, 0.2);
    assert!(
        t < 0.0005 && r.to_degrees() < 0.1,
        "{t} m {} deg {result:?}",
        r.to_degrees()
    );
    assert!(result.converged, "{result:?}");
    assert!(result.inlier_fraction > 0.6, "{result:?}");
}

#[test]
fn point_to_point_recovers_the_pose_through_noise_and_outliers() {
    let (result, t, r) = run(IcpMethod::PointToPoint, 0.0005, 0.2);
    assert!(
        t < 0.0005 && r.to_degrees() < 0.1,
        "{t} m {} deg {result:?}",
        r.to_degrees()
    );
}

#[test]
fn noise_free_registration_is_exact_to_a_tenth_of_a_millimetre() {
    let (result, t, r) = run(IcpMethod::PointToPlane, 0.0, 0.0);
    assert!(t < 1e-4 && r < 1e-4, "{t} m {r} rad {result:?}");
    assert!(result.rmse_m < 1e-4, "{result:?}");
}

#[test]
fn bad_input_is_an_error_not_a_panic() {
    let (model, normals) = plate(0.01, 0.5);
    assert_eq!(
        IcpTarget::new(Vec::new(), None).err(),
        Some(IcpError::Empty("target"))
    );
    assert!(matches!(
        IcpTarget::new(model.clone(), Some(normals[1..].to_vec())),
        Err(IcpError::Normals { .. })
    ));
    let bare = IcpTarget::new(model.clone(), None).expect("target");
    let params = IcpParams::default();
    let id = Isometry3::identity();
    assert_eq!(
        icp(&[], &bare, &id, &params).err(),
        Some(IcpError::Empty("source"))
    );
    assert!(matches!(
        icp(&model, &bare, &id, &params),
        Err(IcpError::Normals { .. })
    ));
    let nan = [Point3::new(f64::NAN, 0.0, 0.0)];
    assert_eq!(
        icp(&nan, &bare, &id, &params).err(),
        Some(IcpError::NonFinite("source"))
    );
    let far: Vec<_> = model
        .iter()
        .map(|p| p + Vector3::new(10.0, 0.0, 0.0))
        .collect();
    assert!(matches!(
        icp(
            &far,
            &bare,
            &id,
            &IcpParams {
                method: IcpMethod::PointToPoint,
                ..params.clone()
            }
        ),
        Err(IcpError::TooFewCorrespondences { .. })
    ));
    // A line of points fixes no rotation about itself.
    let line: Vec<_> = (0..50)
        .map(|i| Point3::new(i as f64 * 0.01, 0.0, 0.0))
        .collect();
    let line_target = IcpTarget::new(line.clone(), None).expect("target");
    assert!(matches!(
        icp(
            &line,
            &line_target,
            &id,
            &IcpParams {
                method: IcpMethod::PointToPoint,
                ..params.clone()
            }
        ),
        Err(IcpError::Degenerate(_))
    ));
    // A bare plane fixes neither x, y nor yaw.
    let plane: Vec<_> = (0..400)
        .map(|i| Point3::new((i % 20) as f64 * 0.01, (i / 20) as f64 * 0.01, 0.0))
        .collect();
    let up = vec![Vector3::z(); plane.len()];
    let plane_target = IcpTarget::new(plane.clone(), Some(up)).expect("target");
    assert!(matches!(
        icp(&plane, &plane_target, &id, &params),
        Err(IcpError::Degenerate(_))
    ));
}

#[test]
fn estimated_normals_of_the_top_face_point_up() {
    let (model, _) = plate(0.004, 0.5);
    let target =
        IcpTarget::with_estimated_normals(model, 8, &Point3::new(0.0, 0.0, 1.0)).expect("t");
    let normals = target.normals().expect("normals");
    let top = target
        .points()
        .iter()
        .zip(normals)
        .filter(|(p, _)| p.z == 0.0 && p.x.abs() < 0.14 && p.y.abs() < 0.09)
        .filter(|(p, _)| HOLES.iter().all(|h| (p.x - h[0]).hypot(p.y - h[1]) > 0.012));
    for (p, n) in top {
        assert!(n.z > 0.999, "{p} {n}");
    }
}

#[test]
fn hole_frames_follow_the_registration_and_the_rim_refines_them() {
    let truth = Isometry3::new(Vector3::new(0.5, 0.1, 0.02), Vector3::new(0.0, 0.0, 0.4));
    let model_holes: Vec<_> = HOLES
        .iter()
        .map(|h| Isometry3::translation(h[0], h[1], 0.0))
        .collect();
    let frames = hole_frames_from_registration(&truth, &model_holes);
    for (f, h) in frames.iter().zip(HOLES) {
        let expect = truth * Point3::new(h[0], h[1], 0.0);
        assert!((f.translation.vector - expect.coords).norm() < 1e-12);
    }
    // A camera-like cloud: 1 mm grid, 0.3 mm noise, the estimate 2 mm off.
    let (model, _) = plate(0.001, 0.31);
    let mut s = 3;
    let cloud: Vec<_> = model
        .iter()
        .map(|p| truth * p + Vector3::new(0.0, 0.0, gaussian(&mut s) * 0.0003))
        .collect();
    let params = RimParams {
        hole_radius_m: HOLE_R,
        ..RimParams::default()
    };
    // 2 mm off across the axis and 0.8 mm along it: the rim fixes the first, the surface
    // around it the second.
    for (f, h) in frames.iter().zip(HOLES) {
        let guess = f * Translation3::new(0.0015, -0.0013, 0.0008);
        let fit = refine_hole_centre(&cloud, &guess, &params).expect("rim fit");
        let expect = truth * Point3::new(h[0], h[1], 0.0);
        let err = fit.scene_from_hole.translation.vector - expect.coords;
        assert!(err.norm() < 0.0005, "hole {h:?}: {err} m {fit:?}");
        let along = err.dot(&(f.rotation * Vector3::z()));
        assert!(along.abs() < 0.0002, "hole {h:?}: {along} m along the axis");
    }
}
