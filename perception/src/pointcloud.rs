//! Depth back-projection: a masked depth image to a point cloud.
//!
//! Input: a z-depth image (metres along the optical axis, as the renderer writes it;
//! non-finite or non-positive where nothing was hit), the camera [`Intrinsics`] and
//! optionally a [`Mask`] selecting pixels (e.g. the workpiece). Output: one 3-D point per
//! selected pixel with a valid depth, at the pixel centre, in the camera frame (OpenCV axes)
//! or, given `world_from_camera`, in the world. The output `Vec` is cleared and refilled, so
//! a steady loop allocates nothing. No filtering, normals or registration here.

use nalgebra::{Isometry3, Point2, Point3};

use crate::camera::Intrinsics;
use crate::error::{PerceptionError, Result, check_len};
use crate::mask::Mask;

/// Camera-frame points of every pixel with a valid depth (and, with a mask, a positive
/// mask value). Points come in row-major pixel order.
pub fn backproject_depth(
    intrinsics: &Intrinsics,
    depth_m: &[f32],
    mask: Option<&Mask>,
    out: &mut Vec<Point3<f64>>,
) -> Result<()> {
    backproject_into(intrinsics, depth_m, mask, out, |p| p)
}

/// Like [`backproject_depth`], with each point mapped to the world:
/// `world_from_camera * point_in_camera`.
pub fn backproject_depth_world(
    intrinsics: &Intrinsics,
    depth_m: &[f32],
    mask: Option<&Mask>,
    world_from_camera: &Isometry3<f64>,
    out: &mut Vec<Point3<f64>>,
) -> Result<()> {
    backproject_into(intrinsics, depth_m, mask, out, |p| world_from_camera * p)
}

/// The arithmetic mean of `points`, or `None` for an empty cloud.
pub fn centroid(points: &[Point3<f64>]) -> Option<Point3<f64>> {
    let n = points.len();
    (n > 0).then(|| {
        let sum = points
            .iter()
            .fold(nalgebra::Vector3::zeros(), |acc, p| acc + p.coords);
        Point3::from(sum / n as f64)
    })
}

/// One point per occupied cubic voxel of side `voxel_m`: the mean of the points in it.
/// Voxels come out in lexicographic order of their integer coordinates, so the result does
/// not depend on the input order's hash or thread schedule (it is a pure function of the
/// multiset of points). Non-finite points are dropped; `voxel_m <= 0` returns the finite
/// points unchanged.
pub fn voxel_downsample(points: &[Point3<f64>], voxel_m: f64) -> Vec<Point3<f64>> {
    let finite = points
        .iter()
        .filter(|p| p.coords.iter().all(|c| c.is_finite()));
    if !(voxel_m > 0.0 && voxel_m.is_finite()) {
        return finite.copied().collect();
    }
    let mut keyed: Vec<([i64; 3], Point3<f64>)> = finite
        .map(|p| {
            let k = |c: f64| (c / voxel_m).floor() as i64;
            ([k(p.x), k(p.y), k(p.z)], *p)
        })
        .collect();
    // Stable sort: equal keys keep their input order, so the sums are reproducible.
    keyed.sort_by_key(|k| k.0);
    let mut out = Vec::new();
    let mut i = 0;
    while i < keyed.len() {
        let key = keyed[i].0;
        let mut sum = nalgebra::Vector3::zeros();
        let mut n = 0usize;
        while i < keyed.len() && keyed[i].0 == key {
            sum += keyed[i].1.coords;
            n += 1;
            i += 1;
        }
        out.push(Point3::from(sum / n as f64));
    }
    out
}

fn backproject_into(
    intrinsics: &Intrinsics,
    depth_m: &[f32],
    mask: Option<&Mask>,
    out: &mut Vec<Point3<f64>>,
    to_output: impl Fn(Point3<f64>) -> Point3<f64>,
) -> Result<()> {
    intrinsics.validate()?;
    let (w, h) = (intrinsics.width, intrinsics.height);
    check_len("depth image", w, h, 1, depth_m.len())?;
    if let Some(m) = mask {
        m.check_size()?;
        if (m.width, m.height) != (w, h) {
            return Err(PerceptionError::SizeMismatch {
                what: "mask vs depth image".into(),
                left_width: m.width,
                left_height: m.height,
                right_width: w,
                right_height: h,
            });
        }
    }
    out.clear();
    for v in 0..h {
        for u in 0..w {
            let i = v as usize * w as usize + u as usize;
            let z = f64::from(depth_m[i]);
            let selected = mask.is_none_or(|m| m.data[i] != 0);
            if !selected || !z.is_finite() || z <= 0.0 {
                continue;
            }
            let pixel = Point2::new(f64::from(u) + 0.5, f64::from(v) + 0.5);
            out.push(to_output(intrinsics.unproject(&pixel, z)));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::robot_camera;
    use nalgebra::Vector3;

    /// Z-depth of the world floor z = 0 at pixel (u, v) for a camera at `world_from_camera`.
    fn floor_depth(k: &Intrinsics, world_from_camera: &Isometry3<f64>) -> Vec<f32> {
        let mut depth = Vec::new();
        let (origin, rot) = (
            world_from_camera.translation.vector,
            world_from_camera.rotation,
        );
        for v in 0..k.height {
            for u in 0..k.width {
                let ray_cam =
                    k.unproject(&Point2::new(f64::from(u) + 0.5, f64::from(v) + 0.5), 1.0);
                let ray = rot * ray_cam.coords;
                // origin.z + s * ray.z = 0; the ray's camera z is 1, so s is the z-depth.
                let s = -origin.z / ray.z;
                depth.push(if s > 0.0 { s as f32 } else { f32::INFINITY });
            }
        }
        depth
    }

    #[test]
    fn voxel_downsampling_averages_each_voxel_in_a_fixed_order() {
        let points = vec![
            Point3::new(0.25, 0.25, 0.25),
            Point3::new(1.5, 0.5, 0.5),
            Point3::new(0.75, 0.75, 0.75),
            Point3::new(f64::NAN, 0.0, 0.0),
        ];
        let out = voxel_downsample(&points, 1.0);
        assert_eq!(
            out,
            vec![Point3::new(0.5, 0.5, 0.5), Point3::new(1.5, 0.5, 0.5)]
        );
        let mut reversed = points.clone();
        reversed.reverse();
        assert_eq!(voxel_downsample(&reversed, 1.0), out);
        assert_eq!(voxel_downsample(&points, 0.0).len(), 3);
    }

    #[test]
    fn floor_depth_back_projects_onto_the_floor() {
        let (k, world_from_camera, _) = robot_camera(64, 48);
        let depth = floor_depth(&k, &world_from_camera);
        let mut cloud = Vec::new();
        backproject_depth_world(&k, &depth, None, &world_from_camera, &mut cloud).expect("ok");
        let valid = depth.iter().filter(|d| d.is_finite()).count();
        assert_eq!(cloud.len(), valid);
        assert!(
            valid > k.pixel_count() / 2,
            "most of the image sees the floor"
        );
        for p in &cloud {
            // f32 depth: relative error ~6e-8 of a few metres.
            assert!(p.z.abs() < 1e-5, "point {p} is off the floor");
        }
        // In the camera frame the same points satisfy n . p = d for the floor plane.
        backproject_depth(&k, &depth, None, &mut cloud).expect("ok");
        let camera_from_world = world_from_camera.inverse();
        let n = camera_from_world.rotation * Vector3::z();
        let d = (camera_from_world * Point3::origin()).coords.dot(&n);
        for p in &cloud {
            assert!((p.coords.dot(&n) - d).abs() < 1e-5);
        }
    }

    #[test]
    fn mask_and_invalid_depths_are_skipped() {
        let (k, _, _) = robot_camera(4, 2);
        let depth = [1.0, f32::NAN, 2.0, 0.0, 1.0, 1.0, f32::INFINITY, -1.0];
        let mask = Mask::from_data(4, 2, vec![1, 1, 0, 1, 1, 1, 1, 1]).expect("ok");
        let mut cloud = Vec::new();
        backproject_depth(&k, &depth, Some(&mask), &mut cloud).expect("ok");
        assert_eq!(cloud.len(), 3, "pixels 0, 4 and 5");
        let expected = k.unproject(&Point2::new(1.5, 1.5), 1.0);
        assert!((cloud[2] - expected).norm() < 1e-12);
        let c = centroid(&cloud).expect("non-empty");
        assert!((c.z - 1.0).abs() < 1e-12);
        assert!(backproject_depth(&k, &depth[..7], None, &mut cloud).is_err());
        assert!(backproject_depth(&k, &depth, Some(&Mask::new(2, 4)), &mut cloud).is_err());
    }
}
