//! The floor pipeline end to end, through the public API only: a class-id image of a floor
//! with a box on it and segmentation speckle becomes a mask, is closed, and is projected
//! onto the bird's-eye grid. Protects the claim that closing is what keeps speckle from
//! hiding the floor in nearest-boundary mode, and that the box's near face lands where it
//! stands.

use nalgebra::{
    Isometry3, Matrix3, Point2, Point3, Rotation3, Translation3, UnitQuaternion, Vector3,
};
use roboloop_perception::{
    BevGrid, BevProjector, BevSpec, CellObservation, Intrinsics, Mask, Morphology, ObstacleMode,
    StructuringElement, analytic_ground_homography,
};

const FLOOR: u8 = 1;
const BOX: u8 = 2;
const WALL: u8 = 3;

/// Camera 0.5 m above the world origin, looking along +x, pitched down 0.5 rad.
fn camera_pose() -> Isometry3<f64> {
    let (s, c) = 0.5f64.sin_cos();
    let forward = Vector3::new(c, 0.0, -s);
    let right = Vector3::new(0.0, -1.0, 0.0);
    let rot = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[
        right,
        forward.cross(&right),
        forward,
    ]));
    Isometry3::from_parts(
        Translation3::new(0.0, 0.0, 0.5),
        UnitQuaternion::from_rotation_matrix(&rot),
    )
}

/// Ray parameter where `origin + t dir` enters the axis-aligned box, if it does.
fn ray_box(
    origin: &Point3<f64>,
    dir: &Vector3<f64>,
    lo: &Point3<f64>,
    hi: &Point3<f64>,
) -> Option<f64> {
    let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
    for a in 0..3 {
        let (ta, tb) = ((lo[a] - origin[a]) / dir[a], (hi[a] - origin[a]) / dir[a]);
        t0 = t0.max(ta.min(tb));
        t1 = t1.min(ta.max(tb));
    }
    (t0 <= t1).then_some(t0)
}

/// Class ids as a perfect segmenter would see them, with ~4 % of floor pixels flipped to
/// class 0 (deterministically), as a real network's speckle.
fn class_ids(k: &Intrinsics, world_from_camera: &Isometry3<f64>) -> Vec<u8> {
    let (lo, hi) = (Point3::new(1.5, -0.2, 0.0), Point3::new(1.8, 0.2, 0.3));
    let origin = world_from_camera * Point3::origin();
    let mut state = 0x2545_F491u32;
    let mut ids = Vec::new();
    for v in 0..k.height {
        for u in 0..k.width {
            let ray_cam = k.unproject(&Point2::new(f64::from(u) + 0.5, f64::from(v) + 0.5), 1.0);
            let dir = world_from_camera.rotation * ray_cam.coords;
            let ground_t = (dir.z < 0.0).then(|| -origin.z / dir.z);
            let box_t = ray_box(&origin, &dir, &lo, &hi);
            state ^= state << 13;
            state ^= state >> 17;
            state ^= state << 5;
            ids.push(match (ground_t, box_t) {
                (_, Some(b)) if ground_t.is_none_or(|g| b < g) => BOX,
                (Some(_), _) if state % 100 < 4 => 0,
                (Some(_), _) => FLOOR,
                (None, _) => WALL,
            });
        }
    }
    ids
}

fn project(projector: &mut BevProjector, mask: &Mask) -> BevGrid {
    let mut grid = projector.new_grid();
    projector.project(mask, &mut grid).expect("sizes agree");
    grid
}

fn cells_where(
    grid: &BevGrid,
    pred: impl Fn(Point2<f64>) -> bool,
) -> Vec<(Point2<f64>, CellObservation)> {
    let mut out = Vec::new();
    for iy in 0..grid.spec.cells_y {
        for ix in 0..grid.spec.cells_x {
            let c = grid.spec.cell_center(ix, iy);
            if pred(c) {
                out.push((c, grid.get(ix, iy).expect("inside")));
            }
        }
    }
    out
}

#[test]
fn closed_floor_mask_projects_free_floor_and_the_box_face() {
    let k = Intrinsics::from_fov(160, 120, 1.2).expect("valid");
    let world_from_camera = camera_pose();
    let h = analytic_ground_homography(&k.k_matrix(), &world_from_camera.inverse()).expect("ok");
    let raw = Mask::from_class_ids(
        k.width,
        k.height,
        &class_ids(&k, &world_from_camera),
        &[FLOOR],
    )
    .expect("sized");
    let mut closed = Mask::default();
    Morphology::new()
        .close(&raw, StructuringElement::Disc { radius: 2 }, &mut closed)
        .expect("sized");

    let spec = BevSpec {
        obstacles: ObstacleMode::NearestBoundary,
        max_range_m: 3.0,
        ..BevSpec::default()
    };
    let mut projector = BevProjector::new(spec, k.width, k.height, &h).expect("valid");
    let (noisy, clean) = (
        project(&mut projector, &raw),
        project(&mut projector, &closed),
    );

    // The floor in front of the box, inside the field of view.
    let in_front = |c: Point2<f64>| (0.45..1.45).contains(&c.x) && c.y.abs() < 0.3;
    let free = |cells: &[(Point2<f64>, CellObservation)]| {
        cells
            .iter()
            .filter(|(_, o)| *o == CellObservation::Free)
            .count()
    };
    let front_clean = cells_where(&clean, in_front);
    let front_noisy = cells_where(&noisy, in_front);
    assert_eq!(
        free(&front_clean),
        front_clean.len(),
        "closed mask: all free in front"
    );
    assert!(
        free(&front_noisy) < front_noisy.len() * 3 / 4,
        "speckle should hide much of the floor without closing ({} of {} free)",
        free(&front_noisy),
        front_noisy.len()
    );

    // The box's near face at x = 1.5 m is the obstacle boundary, for every lateral cell.
    let face = cells_where(&clean, |c| c.y.abs() < 0.18 && (1.4..2.5).contains(&c.x));
    let obstacle_x: Vec<f64> = face
        .iter()
        .filter(|(_, o)| *o == CellObservation::Obstacle)
        .map(|(c, _)| c.x)
        .collect();
    // Found along ground rays, the boundary is the near edge of the first obstacle pixel's
    // floor footprint: up to that footprint (a few centimetres here) short of the face.
    assert!(
        obstacle_x.iter().all(|&x| (1.43..1.6).contains(&x)),
        "{obstacle_x:?}"
    );
    // Cell centres sit at odd hundredths of a metre: 18 lateral cells have |y| < 0.18 m.
    let face_rows = |c: Point2<f64>| c.y.abs() < 0.18 && (1.43..1.6).contains(&c.x);
    let lateral_hits = cells_where(&clean, face_rows)
        .iter()
        .filter(|(_, o)| *o == CellObservation::Obstacle)
        .map(|(c, _)| ((c.y + 2.0) / 0.02).floor() as i64)
        .collect::<std::collections::BTreeSet<_>>();
    assert_eq!(
        lateral_hits.len(),
        18,
        "the face spans the box width: {lateral_hits:?}"
    );
    // Behind the box is occluded.
    for (c, o) in cells_where(&clean, |c| c.y.abs() < 0.1 && (1.9..2.5).contains(&c.x)) {
        assert_eq!(o, CellObservation::Unknown, "cell {c} behind the box");
    }
}
