use super::*;
use crate::test_support::robot_camera;

/// A mask that is 1 where the pixel centre's ground point satisfies `floor`.
fn mask_of(h: &Homography, w: u32, ht: u32, floor: impl Fn(&Point2<f64>) -> bool) -> Mask {
    let inv = h.inverse().expect("invertible");
    Mask::from_fn(w, ht, |i, j| {
        let p = Point2::new(f64::from(i) + 0.5, f64::from(j) + 0.5);
        inv.apply_in_front(&p).is_some_and(|g| floor(&g))
    })
}

fn spec(obstacles: ObstacleMode) -> BevSpec {
    BevSpec {
        max_range_m: 3.0,
        obstacles,
        ..BevSpec::default()
    }
}

#[test]
fn a_floor_rectangle_lands_in_its_cells() {
    // 160x120, 1.2 rad, 0.5 m high, pitched 0.5 rad: the floor is visible from 0.34 m.
    let (_, _, h) = robot_camera(160, 120);
    let rect = |g: &Point2<f64>| (0.8..1.6).contains(&g.x) && (-0.3..0.3).contains(&g.y);
    let mask = mask_of(&h, 160, 120, rect);
    let mut projector =
        BevProjector::new(spec(ObstacleMode::Footprint), 160, 120, &h).expect("valid");
    let mut grid = projector.new_grid();
    projector.project(&mask, &mut grid).expect("sizes agree");
    // Pixel footprints at 1.6 m: about 5 cm along the ray, 1.5 cm across.
    let (mx, my) = (0.05, 0.03);
    let (mut checked_free, mut checked_obstacle) = (0, 0);
    for iy in 0..200 {
        for ix in 0..200 {
            let c = grid.spec.cell_center(ix, iy);
            let cell = grid.get(ix, iy).expect("inside");
            let inner = (0.8 + mx..1.6 - mx).contains(&c.x) && (-0.3 + my..0.3 - my).contains(&c.y);
            let outer = c.x < 0.8 - mx || c.x > 1.6 + mx || c.y.abs() > 0.3 + my;
            if inner {
                assert_eq!(cell, CellObservation::Free, "cell at {c}");
                checked_free += 1;
            } else if outer && cell != CellObservation::Unknown {
                assert_eq!(cell, CellObservation::Obstacle, "cell at {c}");
                checked_obstacle += 1;
            }
            if c.x < 0.3 || c.coords.norm() > 3.0 || (c.x < 1.0 && c.y.abs() > 1.0) {
                assert_eq!(cell, CellObservation::Unknown, "unseen cell at {c}");
            }
        }
    }
    assert!(checked_free > 900 && checked_obstacle > 5000);
    // The free area matches the rectangle's 0.48 m^2 (1200 cells) to a few percent.
    let free = grid.count(CellObservation::Free) as f64;
    assert!((free - 1200.0).abs() < 60.0, "free cells {free}");
}

#[test]
fn nearest_boundary_mode_hides_what_lies_beyond_an_obstacle() {
    // Floor up to a wall base at x = 1.2 m, wall pixels above it, but a floor patch at
    // x in [2.0, 2.5) visible (say over a low obstacle).
    let (_, _, h) = robot_camera(160, 120);
    let floor = |g: &Point2<f64>| g.x < 1.2 || (2.0..2.5).contains(&g.x);
    let mask = mask_of(&h, 160, 120, floor);
    let mut footprint =
        BevProjector::new(spec(ObstacleMode::Footprint), 160, 120, &h).expect("valid");
    let mut boundary =
        BevProjector::new(spec(ObstacleMode::NearestBoundary), 160, 120, &h).expect("valid");
    let (mut a, mut b) = (footprint.new_grid(), boundary.new_grid());
    footprint.project(&mask, &mut a).expect("ok");
    boundary.project(&mask, &mut b).expect("ok");
    let at = |g: &BevGrid, x: f64, y: f64| {
        let (ix, iy) = g.spec.cell_of(&Point2::new(x, y)).expect("in grid");
        g.get(ix, iy).expect("in grid")
    };
    for y in [-0.3, 0.0, 0.25] {
        assert_eq!(at(&a, 1.0, y), CellObservation::Free);
        assert_eq!(at(&b, 1.0, y), CellObservation::Free);
        assert_eq!(at(&a, 1.6, y), CellObservation::Obstacle);
        assert_eq!(at(&b, 1.6, y), CellObservation::Unknown);
        assert_eq!(at(&a, 2.25, y), CellObservation::Free);
        assert_eq!(at(&b, 2.25, y), CellObservation::Unknown);
    }
    // The boundary band: obstacle cells only just beyond x = 1.2 m.
    let obstacle_x: Vec<f64> = (0..200)
        .flat_map(|iy| (0..200).map(move |ix| (ix, iy)))
        .filter(|&(ix, iy)| b.get(ix, iy) == Some(CellObservation::Obstacle))
        .map(|(ix, iy)| b.spec.cell_center(ix, iy).x)
        .collect();
    assert!(!obstacle_x.is_empty());
    assert!(
        obstacle_x.iter().all(|&x| (1.15..1.3).contains(&x)),
        "{obstacle_x:?}"
    );
}

/// The mask of a `160 x 120`, 90-degree camera 0.2 m above the floor at `(0.12, 0)`,
/// tilted down 30 degrees (the rover's), looking at the floor and at `boxes`
/// (`[x0, y0, x1, y1, height]`, vertical boxes on the floor): 1 where a pixel centre's
/// ray meets the floor before any box.
fn rover_view(boxes: &[[f64; 5]]) -> (Mask, Homography) {
    use crate::test_support::floor_camera;
    let k = crate::Intrinsics::from_fov(160, 120, 90_f64.to_radians()).expect("valid");
    let world_from_camera = floor_camera(
        nalgebra::Vector3::new(0.12, 0.0, 0.2),
        0.0,
        30_f64.to_radians(),
    );
    let h = crate::analytic_ground_homography(&k.k_matrix(), &world_from_camera.inverse())
        .expect("above the floor");
    let k_inv = k.k_matrix().try_inverse().expect("invertible");
    let origin = world_from_camera.translation.vector;
    let mask = Mask::from_fn(160, 120, |i, j| {
        let pixel = nalgebra::Vector3::new(f64::from(i) + 0.5, f64::from(j) + 0.5, 1.0);
        let d = world_from_camera.rotation * (k_inv * pixel);
        if d.z >= 0.0 {
            return false;
        }
        let t_floor = -origin.z / d.z;
        !boxes.iter().any(|b| {
            // Slabs: the ray's parameter interval inside the box.
            let (mut lo, mut hi) = (0.0_f64, t_floor);
            for (axis, (min, max)) in [(0, (b[0], b[2])), (1, (b[1], b[3])), (2, (0.0, b[4]))] {
                if d[axis].abs() < 1e-12 {
                    if origin[axis] < min || origin[axis] > max {
                        return false;
                    }
                    continue;
                }
                let (t0, t1) = (
                    (min - origin[axis]) / d[axis],
                    (max - origin[axis]) / d[axis],
                );
                lo = lo.max(t0.min(t1));
                hi = hi.min(t0.max(t1));
            }
            lo <= hi
        })
    });
    (mask, h)
}

#[test]
fn nearest_boundary_marks_the_base_of_a_tall_box_not_its_overhanging_top() {
    // Boxes taller than the camera, ahead and off to the sides of the view, where a
    // camera tilted down sees vertical edges lean outwards by many columns: every
    // obstacle cell must lie on a box's footprint (within two cells), none behind it.
    let layouts: [&[[f64; 5]]; 4] = [
        &[[0.6, 0.2, 0.8, 0.4, 0.3], [0.9, -0.5, 1.1, -0.25, 0.3]],
        &[[0.5, -0.1, 0.7, 0.1, 0.3], [1.2, 0.3, 1.4, 0.6, 0.3]],
        &[[0.7, -0.35, 0.8, -0.15, 0.4], [0.7, 0.15, 0.8, 0.35, 0.4]],
        &[[0.45, 0.3, 0.6, 0.45, 0.3], [1.3, -0.2, 1.45, 0.0, 0.3]],
    ];
    let mut phantoms = 0;
    for boxes in layouts {
        let (mask, h) = rover_view(boxes);
        let spec = BevSpec {
            cells_x: 100,
            cells_y: 200,
            origin_m: Point2::new(0.0, -2.0),
            max_range_m: 2.0,
            obstacles: ObstacleMode::NearestBoundary,
            viewpoint_m: Point2::new(0.12, 0.0),
            ..BevSpec::default()
        };
        let mut projector = BevProjector::new(spec, 160, 120, &h).expect("valid");
        let mut grid = projector.new_grid();
        projector.project(&mask, &mut grid).expect("sizes agree");
        let near_box = |c: &Point2<f64>, margin: f64| {
            boxes.iter().any(|b| {
                (b[0] - margin..=b[2] + margin).contains(&c.x)
                    && (b[1] - margin..=b[3] + margin).contains(&c.y)
            })
        };
        let mut on_boxes = 0;
        for iy in 0..spec.cells_y {
            for ix in 0..spec.cells_x {
                let c = spec.cell_center(ix, iy);
                match grid.get(ix, iy).expect("inside") {
                    CellObservation::Obstacle => {
                        assert!(near_box(&c, 0.04), "phantom obstacle at {c}");
                        on_boxes += 1;
                    }
                    CellObservation::Free => {
                        assert!(!near_box(&c, -0.02), "free inside a box at {c}")
                    }
                    CellObservation::Unknown => {}
                }
            }
        }
        assert!(
            on_boxes > 10,
            "the boxes' near faces are seen: {on_boxes} cells"
        );
        // The old rule, the first non-floor pixel of each image column, puts the tops'
        // overhang far behind the boxes: the scene does exercise the difference.
        let inv = h.inverse().expect("invertible");
        phantoms += (0..160u32)
            .filter_map(|u| (0..120u32).rev().find(|&v| !mask.get(u, v)).map(|v| (u, v)))
            .filter_map(|(u, v)| {
                inv.apply_in_front(&Point2::new(f64::from(u) + 0.5, f64::from(v) + 0.5))
            })
            .filter(|g| g.coords.norm() < 2.0 && !near_box(g, 0.1))
            .count();
    }
    assert!(phantoms > 20, "column boundaries off the boxes: {phantoms}");
}

#[test]
fn projection_reuses_buffers_and_checks_sizes() {
    let (_, _, h) = robot_camera(160, 120);
    let mut projector = BevProjector::new(BevSpec::default(), 160, 120, &h).expect("valid");
    let mut grid = projector.new_grid();
    let ptr = grid.cells.as_ptr();
    let mask = Mask::new(160, 120);
    projector.project(&mask, &mut grid).expect("ok");
    projector.project(&mask, &mut grid).expect("ok");
    assert_eq!(grid.cells.as_ptr(), ptr);
    assert!(projector.project(&Mask::new(80, 60), &mut grid).is_err());
    assert!(projector.sampled_pixel(100, 100).is_some());
    assert!(
        projector.sampled_pixel(0, 0).is_none(),
        "behind the image bottom"
    );
    let bad = BevSpec {
        cell_m: 0.0,
        ..BevSpec::default()
    };
    assert!(BevProjector::new(bad, 160, 120, &h).is_err());
}

#[test]
fn only_visible_cells_are_observed_and_a_stale_grid_is_reset() {
    let (_, _, h) = robot_camera(160, 120);
    let mask = Mask::from_fn(160, 120, |i, j| (i + j) % 7 != 0);
    for mode in [ObstacleMode::Footprint, ObstacleMode::NearestBoundary] {
        let mut projector = BevProjector::new(spec(mode), 160, 120, &h).expect("valid");
        let visible = projector.visible_cells().to_vec();
        assert!(visible.windows(2).all(|w| w[0] < w[1]), "increasing");
        assert!(!visible.is_empty() && visible.len() < projector.spec().cell_count());
        let mut fresh = projector.new_grid();
        projector.project(&mask, &mut fresh).expect("sizes agree");
        // A grid left with other observations gets the same result.
        let mut stale = projector.new_grid();
        stale.cells.fill(CellObservation::Obstacle);
        projector.project(&mask, &mut stale).expect("sizes agree");
        assert_eq!(stale, fresh);
        let mut in_view = vec![false; fresh.cells.len()];
        for &i in &visible {
            in_view[i as usize] = true;
        }
        for (i, &cell) in fresh.cells.iter().enumerate() {
            if !in_view[i] {
                assert_eq!(cell, CellObservation::Unknown, "{mode:?} cell {i}");
            }
        }
        assert!(fresh.count(CellObservation::Free) > 0, "{mode:?}");
        assert!(fresh.count(CellObservation::Obstacle) > 0, "{mode:?}");
        // Every cell with a pixel is visible in footprint mode.
        if mode == ObstacleMode::Footprint {
            let with_pixel = (0..fresh.spec.cells_y)
                .flat_map(|iy| (0..fresh.spec.cells_x).map(move |ix| (ix, iy)))
                .filter(|&(ix, iy)| projector.sampled_pixel(ix, iy).is_some())
                .count();
            assert_eq!(with_pixel, visible.len());
        }
    }
}

#[test]
fn an_overhang_margin_moves_the_obstacle_band_towards_the_camera() {
    // Floor up to x = 1.2 m; with a 0.15 m overhang the obstacle band starts near 1.05 m.
    let (_, _, h) = robot_camera(160, 120);
    let mask = mask_of(&h, 160, 120, |g| g.x < 1.2);
    let band = |overhang: f64| {
        let mut p = BevProjector::new(spec(ObstacleMode::NearestBoundary), 160, 120, &h)
            .expect("valid")
            .with_overhang_m(overhang)
            .expect("valid overhang");
        let mut g = p.new_grid();
        p.project(&mask, &mut g).expect("ok");
        let xs: Vec<f64> = (0..200)
            .flat_map(|iy| (0..200).map(move |ix| (ix, iy)))
            .filter(|&(ix, iy)| {
                g.get(ix, iy) == Some(CellObservation::Obstacle)
                    && g.spec.cell_center(ix, iy).y.abs() < 0.05
            })
            .map(|(ix, iy)| g.spec.cell_center(ix, iy).x)
            .collect();
        let lo = xs.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = xs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        (lo, hi)
    };
    let (lo0, hi0) = band(0.0);
    let (lo, hi) = band(0.15);
    assert!((1.15..1.25).contains(&lo0), "{lo0}");
    assert!((lo0 - 0.15 - lo).abs() < 0.03, "{lo} vs {lo0}");
    assert_eq!(hi, hi0, "the far side of the band does not move");
    let p = BevProjector::new(spec(ObstacleMode::NearestBoundary), 160, 120, &h).expect("valid");
    assert!(p.with_overhang_m(f64::NAN).is_err());
}
