//! The rendered image agrees with the pinhole model of `Intrinsics`: small markers land where
//! `K * camera_from_world * X` predicts (class-pixel centroid within 0.5 px), depth is metric
//! z along the optical axis (a fronto-parallel plane at 1 m reads 1 m within 1 mm), and the
//! label image of a floor and a box matches a per-pixel-centre ray cast to >= 99.9 %.
//! Pinned to the GL backend (Mesa llvmpipe here), which needs no GPU.

use nalgebra::{Isometry3, Point2, Point3, Translation3, UnitQuaternion, Vector3};
use roboloop_render::{
    BackendChoice, CameraSpec, Frame, Instance, Material, Mesh, RenderScene, Renderer, look_at,
};

fn renderer() -> Renderer {
    Renderer::new(BackendChoice::Gl).expect("GL adapter (Mesa llvmpipe) available")
}

/// A camera looking obliquely down at the origin region, rolled by `roll_rad` about its
/// optical axis.
fn camera(width: u32, height: u32, fov_x_deg: f32, roll_rad: f64) -> CameraSpec {
    let base = look_at(
        &Point3::new(-1.2, -0.9, 1.1),
        &Point3::new(0.3, 0.2, 0.1),
        &Vector3::z(),
    )
    .expect("valid look_at");
    let roll = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), roll_rad);
    CameraSpec {
        width,
        height,
        fov_x_rad: fov_x_deg.to_radians(),
        near_m: 0.05,
        far_m: 20.0,
        world_from_camera: base * Isometry3::from_parts(Translation3::identity(), roll),
    }
}

#[test]
fn markers_land_where_k_predicts() {
    let mut r = renderer();
    let unit_box = r.add_mesh(&Mesh::unit_box()).expect("mesh");
    // (camera-frame marker positions as fractions of the image and depths) for two cameras.
    let points: [(f64, f64, f64); 6] = [
        (0.5, 0.5, 1.5),
        (0.12, 0.15, 0.8),
        (0.9, 0.2, 2.0),
        (0.2, 0.85, 1.2),
        (0.8, 0.78, 0.6),
        (0.63, 0.41, 3.0),
    ];
    let mut frame = Frame::new();
    for cam in [camera(640, 480, 60.0, 0.0), camera(400, 224, 90.0, 0.7)] {
        let k = cam.intrinsics();
        let mut scene = RenderScene::default();
        let mut expected = Vec::new();
        for (n, &(fu, fv, z)) in points.iter().enumerate() {
            let pixel = Point2::new(fu * f64::from(cam.width), fv * f64::from(cam.height));
            let p_world = cam.world_from_camera * k.unproject(&pixel, z);
            let spin = UnitQuaternion::from_euler_angles(0.3 * n as f32, 0.7, 1.1 * n as f32);
            let mut marker = Instance::new(
                unit_box,
                Isometry3::from_parts(Translation3::from(p_world.coords.cast::<f32>()), spin),
            );
            marker.scale = Vector3::repeat(0.02);
            marker.material = Material::plain([0.9, 0.1, 0.1]);
            marker.class_id = 10 + n as u8;
            scene.instances.push(marker);
            // The prediction goes through the full world -> camera -> K chain.
            let p_cam = cam.world_from_camera.inverse() * p_world;
            expected.push(k.project(&p_cam).expect("in front"));
        }
        r.render(&scene, &cam, &mut frame).expect("render");
        for (n, want) in expected.iter().enumerate() {
            let class = 10 + n as u8;
            let (mut su, mut sv, mut count) = (0.0, 0.0, 0usize);
            for y in 0..frame.height {
                for x in 0..frame.width {
                    if frame.class_id[frame.index(x, y)] == class {
                        su += f64::from(x) + 0.5;
                        sv += f64::from(y) + 0.5;
                        count += 1;
                    }
                }
            }
            assert!(count >= 4, "marker {n} covers {count} px");
            let got = Point2::new(su / count as f64, sv / count as f64);
            let err = (got - want).norm();
            assert!(
                err < 0.5,
                "{}x{} marker {n}: centroid {got} vs K prediction {want} ({err:.3} px, {count} px)",
                cam.width,
                cam.height
            );
        }
    }
}

#[test]
fn fronto_parallel_plane_reads_its_distance() {
    let mut r = renderer();
    let plane = r.add_mesh(&Mesh::plane(10.0)).expect("mesh");
    let cam = camera(160, 120, 70.0, 0.3);
    // Mesh +Z turned to face the camera (camera -z), 1 m in front of it.
    let flip = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    let pose =
        cam.world_from_camera * Isometry3::from_parts(Translation3::new(0.0, 0.0, 1.0), flip);
    let mut scene = RenderScene::default();
    scene
        .instances
        .push(Instance::new(plane, pose.cast::<f32>()));
    let mut frame = Frame::new();
    r.render(&scene, &cam, &mut frame).expect("render");
    let worst = frame
        .depth_m
        .iter()
        .map(|d| (d - 1.0).abs())
        .fold(0.0f32, f32::max);
    assert!(
        worst < 1e-3,
        "worst depth error {worst} m (inf = a pixel missed the plane)"
    );
    assert!(frame.class_id.iter().all(|&c| c == 1));
}

/// Ray parameter (= camera z, since the camera-frame direction has z = 1) where the ray
/// first enters the box of size `size` at `pose`, if it does.
fn hit_box(
    o: &Point3<f64>,
    d: &Vector3<f64>,
    pose: &Isometry3<f64>,
    size: &Vector3<f64>,
) -> Option<f64> {
    let inv = pose.inverse();
    let (o, d) = (inv * o, inv * d);
    let (mut t0, mut t1) = (f64::NEG_INFINITY, f64::INFINITY);
    for a in 0..3 {
        let h = 0.5 * size[a];
        if d[a].abs() < 1e-15 {
            if o[a].abs() > h {
                return None;
            }
            continue;
        }
        let (ta, tb) = ((-h - o[a]) / d[a], (h - o[a]) / d[a]);
        t0 = t0.max(ta.min(tb));
        t1 = t1.min(ta.max(tb));
    }
    (t0 <= t1 && t0 > 0.0).then_some(t0)
}

#[test]
fn labels_match_a_ray_cast_mask() {
    let mut r = renderer();
    let plane = r.add_mesh(&Mesh::plane(2.0)).expect("mesh");
    let unit_box = r.add_mesh(&Mesh::unit_box()).expect("mesh");
    let size = Vector3::new(0.5, 0.3, 0.4);
    let box_pose = Isometry3::from_parts(
        Translation3::new(0.4, 0.3, 0.2),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.5),
    );
    let mut scene = RenderScene::default();
    let mut floor = Instance::new(plane, Isometry3::identity());
    floor.class_id = 1;
    scene.instances.push(floor);
    let mut block = Instance::new(unit_box, box_pose);
    block.scale = size.cast::<f32>();
    block.class_id = 2;
    block.instance_id = 7;
    scene.instances.push(block);
    let cam = camera(320, 240, 75.0, 0.2);
    let mut frame = Frame::new();
    r.render(&scene, &cam, &mut frame).expect("render");

    let k = cam.intrinsics();
    let eye = Point3::from(cam.world_from_camera.translation.vector);
    let (mut agree, mut depth_err_max) = (0usize, 0.0f64);
    let (mut box_px, mut floor_px) = (0, 0);
    for y in 0..frame.height {
        for x in 0..frame.width {
            let pixel = Point2::new(f64::from(x) + 0.5, f64::from(y) + 0.5);
            let d = cam.world_from_camera.rotation * k.unproject(&pixel, 1.0).coords;
            let t_box = hit_box(&eye, &d, &box_pose.cast::<f64>(), &size.cast::<f64>());
            let t_floor = (d.z < 0.0).then(|| -eye.z / d.z).filter(|&t| {
                let p = eye + d * t;
                p.x.abs() <= 2.0 && p.y.abs() <= 2.0
            });
            let (want, t) = match (t_box, t_floor) {
                (Some(b), Some(f)) if b <= f => (2u8, b),
                (Some(b), None) => (2, b),
                (_, Some(f)) => (1, f),
                (None, None) => (0, f64::INFINITY),
            };
            let i = frame.index(x, y);
            box_px += usize::from(want == 2);
            floor_px += usize::from(want == 1);
            if frame.class_id[i] == want {
                agree += 1;
                if want != 0 {
                    depth_err_max = depth_err_max.max((f64::from(frame.depth_m[i]) - t).abs());
                    assert_eq!(frame.instance_id[i], if want == 2 { 7 } else { 1 });
                } else {
                    assert!(frame.depth_m[i].is_infinite());
                }
            }
        }
    }
    let n = frame.pixel_count();
    let fraction = agree as f64 / n as f64;
    assert!(
        box_px > 1000 && floor_px > 10000,
        "scene framing: box {box_px} px, floor {floor_px} px"
    );
    assert!(
        fraction >= 0.999,
        "label agreement {fraction:.5} ({agree}/{n})"
    );
    assert!(
        depth_err_max < 2e-3,
        "depth error up to {depth_err_max} m on agreeing pixels"
    );
}
