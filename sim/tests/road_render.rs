//! The road as the renderer draws it (GL on Mesa llvmpipe, no GPU needed): seen from above,
//! every pixel well inside the road is labelled road and every pixel well outside is
//! terrain, at the bends too, so the chord boxes and joint discs leave no gaps.

use nalgebra::{Isometry3, Point2, Rotation3, Translation3, UnitQuaternion, Vector2, Vector3};
use roboloop_sim::render::{BackendChoice, CameraSpec, Frame, Renderer};
use roboloop_sim::{
    LightSpec, PhysicsSettings, RoadSpec, RoadWorld, SceneView, SemanticClass, SimWorld,
};

/// A camera looking straight down from `height_m` above `xy`, image top towards +Y.
fn nadir_camera(xy: Vector2<f64>, height_m: f64) -> CameraSpec {
    // OpenCV axes: x right = world +X, y down = world -Y, z forward = world -Z.
    let rotation = Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_columns(&[
        Vector3::x(),
        -Vector3::y(),
        -Vector3::z(),
    ]));
    CameraSpec {
        width: 256,
        height: 256,
        fov_x_rad: std::f32::consts::FRAC_PI_2,
        near_m: 0.5,
        far_m: 100.0,
        world_from_camera: Isometry3::from_parts(
            Translation3::new(xy.x, xy.y, height_m),
            UnitQuaternion::from_rotation_matrix(&rotation),
        ),
    }
}

#[test]
fn rendered_road_has_no_gaps_at_bends() {
    let spec = RoadSpec {
        // Tighter than the default curves, to stress the joints.
        min_radius_m: 20.0,
        heading_change_deg: [60.0, 90.0],
        ..RoadSpec::default()
    };
    let road = RoadWorld::build(&spec).expect("road");
    let mut world = SimWorld::new(&PhysicsSettings::default());
    road.add_to(&mut world).expect("objects");
    let mut renderer =
        Renderer::new(BackendChoice::Gl).expect("GL adapter (Mesa llvmpipe) available");
    let light = LightSpec {
        travel_direction: [0.3, 0.2, -1.0],
        color: [1.0, 1.0, 1.0],
        intensity: 1.0,
    };
    let mut view = SceneView::new(&mut renderer, &world, [0.3, 0.3, 0.3], &[light]).expect("scene");
    let c = &road.centreline;
    let half = 0.5 * road.width_m;
    let height = 20.0;
    // One pixel at 20 m and 90 degrees is 0.16 m; chords deviate by their sagitta.
    let chord = 2.0 * spec.marking_offset_m;
    let tolerance = 2.0 * height / 256.0 + chord * chord / (8.0 * spec.min_radius_m);
    let mut frame = Frame::new();
    let (mut checked_road, mut checked_terrain) = (0, 0);
    for s in [30.0, 60.0, 90.0, 120.0] {
        let camera = nadir_camera(c.point_at(s), height);
        renderer
            .render(view.update(&world), &camera, &mut frame)
            .expect("render");
        for v in 0..frame.height {
            for u in 0..frame.width {
                let i = (v * frame.width + u) as usize;
                let depth = f64::from(frame.depth_m[i]);
                assert!(
                    depth.is_finite(),
                    "background at ({u}, {v}): the ground must fill the view"
                );
                let p_cam = frame
                    .intrinsics
                    .unproject(&Point2::new(f64::from(u) + 0.5, f64::from(v) + 0.5), depth);
                let p = frame.world_from_camera * p_cam;
                let d = c.project(Vector2::new(p.x, p.y)).distance_m;
                let class = frame.class_id[i];
                if d < half - tolerance {
                    assert_eq!(
                        class,
                        SemanticClass::Road.id(),
                        "view at s = {s}: pixel ({u}, {v}) {d:.2} m from the centre is not road"
                    );
                    checked_road += 1;
                } else if d > half + tolerance {
                    assert_eq!(
                        class,
                        SemanticClass::Terrain.id(),
                        "view at s = {s}: pixel ({u}, {v}) {d:.2} m from the centre is not terrain"
                    );
                    checked_terrain += 1;
                }
            }
        }
    }
    println!("checked {checked_road} road and {checked_terrain} terrain pixels");
    assert!(checked_road > 10_000 && checked_terrain > 50_000);
}
