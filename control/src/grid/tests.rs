//! Unit tests of the grid module.

use super::*;

fn map(width: usize, height: usize) -> GridMap {
    GridMap::new([-1.0, 2.0], 0.1, width, height).expect("valid grid")
}

#[test]
fn world_and_cell_round_trip_through_the_centre() {
    let m = map(20, 10);
    let cell = m.world_to_cell([-0.05, 2.95]).expect("inside");
    assert_eq!(cell, Cell { ix: 9, iy: 9 });
    let [x, y] = m.cell_to_world(cell);
    assert!((x + 0.05).abs() < 1e-12 && (y - 2.95).abs() < 1e-12);
    assert_eq!(m.world_to_cell([-1.01, 2.5]), None);
    assert_eq!(m.world_to_cell([1.0, 2.5]), None, "upper edge is exclusive");
    assert_eq!(m.world_to_cell([f64::NAN, 2.5]), None);
}

#[test]
fn bad_geometry_is_an_error() {
    assert!(matches!(
        GridMap::new([0.0, 0.0], 0.0, 10, 10),
        Err(GridError::Resolution { .. })
    ));
    assert!(matches!(
        GridMap::new([f64::NAN, 0.0], 0.1, 10, 10),
        Err(GridError::Origin { .. })
    ));
    assert!(matches!(
        GridMap::new([0.0, 0.0], 0.1, 0, 10),
        Err(GridError::Size { .. })
    ));
}

#[test]
fn fusion_accumulates_log_odds_and_decays() {
    let mut m = map(2, 1);
    let hit = [0.8_f32, 0.5];
    m.fuse_observation(&hit).expect("sizes match");
    let c0 = Cell { ix: 0, iy: 0 };
    assert!(
        (m.probability(c0) - 0.8).abs() < 1e-5,
        "one hit from unknown"
    );
    assert!(m.is_occupied(c0), "0.8 > 0.65");
    m.fuse_observation(&hit).expect("sizes match");
    // logit(0.8) * 2 = ln(16): p = 16 / 17.
    assert!((m.probability(c0) - 16.0 / 17.0).abs() < 1e-5);
    assert!(m.is_free(Cell { ix: 1, iy: 0 }), "0.5 means not observed");
    let before = m.probability(c0);
    m.decay_unseen(0.0, |i| i == 0);
    assert_eq!(m.probability(c0), before, "a cell in view does not decay");
    m.decay_unseen(0.5, |_| false);
    assert!(
        (m.probability(c0) - 0.8).abs() < 1e-5,
        "half of ln(16) is logit(0.8)"
    );
    m.decay(0.0);
    assert!((m.probability(c0) - 0.5).abs() < 1e-6);
    assert!(m.fuse_observation(&[0.1]).is_err());
    for _ in 0..50 {
        m.fuse_observation(&[1.0, f32::NAN]).expect("sizes match");
    }
    let l_max = 1.0 / (1.0 + (-3.5_f32).exp());
    assert!(
        (m.probability(c0) - l_max).abs() < 1e-5,
        "clamped at max log-odds"
    );
    m.fuse_observation(&[0.5, 0.2]).expect("sizes match");
    m.decay_unseen(0.0, |_| false);
    let c1 = Cell { ix: 1, iy: 0 };
    assert!(
        (m.probability(c1) - 0.2).abs() < 1e-5,
        "free evidence is kept"
    );
    assert!(
        (m.probability(c0) - 0.5).abs() < 1e-6,
        "unseen obstacle evidence fades"
    );
}

#[test]
fn distance_transform_matches_brute_force() {
    let mut m = map(23, 17);
    for (ix, iy) in [(3, 4), (20, 1), (11, 11), (12, 11), (0, 16)] {
        m.set_obstacle(Cell { ix, iy });
    }
    let dt = m.distance_transform();
    let g = *m.geometry();
    for (i, &d) in dt.iter().enumerate() {
        let c = g.cell(i);
        let brute = (0..g.len())
            .filter(|&j| m.is_occupied(g.cell(j)))
            .map(|j| {
                let o = g.cell(j);
                (c.ix.abs_diff(o.ix) as f64).hypot(c.iy.abs_diff(o.iy) as f64) * 0.1
            })
            .fold(f64::INFINITY, f64::min);
        assert!((d - brute).abs() < 1e-9, "cell {c:?}: {d} vs {brute}");
    }
    assert!(
        map(5, 5)
            .distance_transform()
            .iter()
            .all(|d| d.is_infinite())
    );
}

#[test]
fn inflation_bands_follow_the_costmap_rule() {
    let mut m = GridMap::new([0.0, 0.0], 0.05, 40, 1).expect("valid grid");
    m.set_obstacle(Cell { ix: 0, iy: 0 });
    let params = InflationParams::default();
    let costs = m.inflate(&params);
    let at = |ix| costs.cost(Cell { ix, iy: 0 });
    assert_eq!(at(0), LETHAL_COST);
    assert_eq!(at(4), INSCRIBED_COST, "0.20 m: on the robot radius");
    let expected = (252.0 * (-5.0_f64 * 0.05).exp()).round() as u8;
    assert_eq!(at(5), expected, "0.25 m");
    assert!(at(6) < at(5) && at(11) > 0, "decays out to 0.6 m");
    assert_eq!(at(13), 0, "0.65 m: outside the band");
    assert_eq!(
        costs.cost(Cell { ix: 99, iy: 0 }),
        LETHAL_COST,
        "outside the grid"
    );
}

#[test]
fn clearance_is_the_distance_to_an_obstacle_face() {
    let mut m = GridMap::new([0.0, 0.0], 0.05, 60, 60).expect("valid grid");
    m.set_obstacle_rect_m([1.0, 0.0], [3.0, 3.0]);
    let costs = m.inflate(&InflationParams::default());
    for x in [0.3, 0.55, 0.8, 0.93] {
        let clearance = costs.clearance_m([x, 1.5]);
        assert!((clearance - (1.0 - x)).abs() < 1e-9, "x {x}: {clearance}");
    }
    assert_eq!(costs.clearance_m([1.2, 1.5]), 0.0, "inside the obstacle");
}

/// `CostGrid::clearance_m` as first written (floor, clamps and `world_to_cell`), which the
/// fused version must equal bit for bit.
fn clearance_reference(costs: &CostGrid, point_m: [f64; 2]) -> f64 {
    let g = costs.geometry();
    let fx = (point_m[0] - g.origin_m[0]) / g.resolution_m - 0.5;
    let fy = (point_m[1] - g.origin_m[1]) / g.resolution_m - 0.5;
    if g.world_to_cell(point_m).is_none() {
        return 0.0;
    }
    let x0 = fx.floor().clamp(0.0, (g.width - 1) as f64);
    let y0 = fy.floor().clamp(0.0, (g.height - 1) as f64);
    let (ix, iy) = (x0 as usize, y0 as usize);
    let (ix1, iy1) = ((ix + 1).min(g.width - 1), (iy + 1).min(g.height - 1));
    let (tx, ty) = ((fx - x0).clamp(0.0, 1.0), (fy - y0).clamp(0.0, 1.0));
    let d = |ix, iy| costs.distance_m(Cell { ix, iy });
    let (d00, d10, d01, d11) = (d(ix, iy), d(ix1, iy), d(ix, iy1), d(ix1, iy1));
    if !(d00.is_finite() && d10.is_finite() && d01.is_finite() && d11.is_finite()) {
        return d00.min(d10).min(d01).min(d11).max(0.0);
    }
    let top = d00 + (d10 - d00) * tx;
    let bottom = d01 + (d11 - d01) * tx;
    (top + (bottom - top) * ty - 0.5 * g.resolution_m).max(0.0)
}

#[test]
fn clearance_equals_its_reference_bit_for_bit() {
    let mut m = GridMap::new([-0.7, 0.3], 0.05, 40, 30).expect("valid grid");
    m.set_obstacle_rect_m([0.1, 0.8], [0.4, 1.1]);
    m.set_obstacle(Cell { ix: 39, iy: 0 });
    for costs in [
        m.inflate(&InflationParams::default()),
        // A distance horizon leaves far cells infinite: the interpolation's other branch.
        {
            let mut c = CostGrid::with_distance_horizon(*m.geometry(), 0.2);
            c.update(&m, &InflationParams::default());
            c
        },
    ] {
        // Every edge, corner and cell centre, and points off the grid on each side.
        for i in -3..=170 {
            for j in -3..=130 {
                let p = [-0.7 + f64::from(i) * 0.0125, 0.3 + f64::from(j) * 0.0125];
                for q in [p, [p[0].next_up(), p[1].next_down()]] {
                    assert_eq!(
                        costs.clearance_m(q).to_bits(),
                        clearance_reference(&costs, q).to_bits(),
                        "{q:?}"
                    );
                }
            }
        }
        assert_eq!(costs.clearance_m([f64::NAN, 0.5]), 0.0);
    }
}

#[test]
fn segment_cost_integrates_length_and_stops_at_inscribed_cells() {
    let mut m = GridMap::new([0.0, 0.0], 0.1, 30, 30).expect("valid grid");
    let free = m.inflate(&InflationParams::default());
    let cost = free
        .segment_cost([0.05, 0.05], [2.05, 1.55], 3.0)
        .expect("free");
    assert!(
        (cost - 2.0_f64.hypot(1.5)).abs() < 1e-9,
        "free floor costs its length"
    );
    m.set_obstacle(Cell { ix: 10, iy: 10 });
    let costs = m.inflate(&InflationParams::default());
    assert!(
        costs
            .segment_cost([0.05, 0.05], [2.05, 2.05], 1.0)
            .is_none()
    );
    let far = costs
        .segment_cost([0.05, 2.85], [2.85, 2.85], 1.0)
        .expect("clear");
    let near = costs
        .segment_cost([0.05, 1.45], [2.85, 1.45], 1.0)
        .expect("clear");
    assert!(
        near > far + 0.1,
        "the safety band adds cost: {near} vs {far}"
    );
    assert!(costs.segment_cost([0.05, 0.05], [3.5, 0.05], 1.0).is_none());
}

#[test]
fn diagonal_segment_through_a_corner_checks_the_side_cells() {
    let mut m = GridMap::new([0.0, 0.0], 1.0, 4, 4).expect("valid grid");
    m.set_obstacle(Cell { ix: 1, iy: 0 });
    m.set_obstacle(Cell { ix: 0, iy: 1 });
    let params = InflationParams {
        robot_radius_m: 0.1,
        inflation_radius_m: 0.1,
        cost_scaling_per_m: 1.0,
    };
    let costs = m.inflate(&params);
    assert!(costs.segment_cost([0.5, 0.5], [1.5, 1.5], 0.0).is_none());
}

#[test]
fn fusing_only_the_observed_cells_equals_fusing_the_whole_map() {
    let (mut a, mut b) = (map(8, 6), map(8, 6));
    let mut obs = vec![0.5_f32; 48];
    let seen = [3usize, 4, 17, 30, 47];
    for (k, &i) in seen.iter().enumerate() {
        obs[i] = if k % 2 == 0 { 0.85 } else { 0.3 };
    }
    for _ in 0..5 {
        a.fuse_observation(&obs).expect("sizes match");
        b.fuse_observation_at(&seen, &obs).expect("sizes match");
    }
    for i in 0..48 {
        let c = a.geometry().cell(i);
        assert_eq!(
            a.probability(c).to_bits(),
            b.probability(c).to_bits(),
            "cell {i}"
        );
    }
    assert!(b.fuse_observation_at(&seen, &[0.5]).is_err());
}

/// A grid with a wall and random frames of observations over it, each followed by
/// `check(map, frame)`. Frames both add and remove obstacles (free observations and
/// decay), in patches and single cells; returns the number of cell flips.
fn random_frames(frames: usize, mut check: impl FnMut(&GridMap, usize)) -> usize {
    let mut m = GridMap::new([-1.0, 2.0], 0.05, 61, 43).expect("valid grid");
    m.set_obstacle_rect_m([-1.0, 2.0], [2.0, 2.04]);
    let mut state = 0x9e37_79b9_u32;
    let mut next = move |n: usize| {
        state ^= state << 13;
        state ^= state >> 17;
        state ^= state << 5;
        state as usize % n
    };
    let g = *m.geometry();
    let mut flips = 0;
    let mut was: Vec<bool> = (0..g.len()).map(|i| m.is_occupied(g.cell(i))).collect();
    for frame in 0..frames {
        let mut obs = vec![0.5_f32; g.len()];
        let (cx, cy, r) = (next(g.width), next(g.height), 1 + next(6));
        let p = [0.9, 0.1, 0.8, 0.3][next(4)];
        for iy in cy.saturating_sub(r)..(cy + r).min(g.height) {
            for ix in cx.saturating_sub(r)..(cx + r).min(g.width) {
                obs[g.index(Cell { ix, iy })] = p;
            }
        }
        obs[next(g.len())] = 0.95;
        m.fuse_observation(&obs).expect("sizes match");
        if frame % 17 == 16 {
            m.decay(0.6);
        }
        check(&m, frame);
        for (i, w) in was.iter_mut().enumerate() {
            let now = m.is_occupied(g.cell(i));
            flips += usize::from(now != *w);
            *w = now;
        }
    }
    flips
}

#[test]
fn incremental_cost_updates_equal_full_transforms_bit_for_bit() {
    // One long-lived cost grid updated after every random frame: its distances and costs
    // must equal, bit for bit, the full distance transform's and a fresh grid's.
    let params = InflationParams::default();
    let mut costs: Option<CostGrid> = None;
    let flips = random_frames(120, |m, frame| {
        let costs = costs.get_or_insert_with(|| CostGrid::new(*m.geometry()));
        if frame == 60 {
            // Same map, other inflation: every cost is recomputed.
            let other = InflationParams {
                inflation_radius_m: 0.3,
                ..params.clone()
            };
            costs.update(m, &other);
            assert_eq!(costs.costs(), m.inflate(&other).costs(), "frame {frame}");
        }
        costs.update(m, &params);
        let full = m.distance_transform();
        let g = m.geometry();
        for (i, d) in full.iter().enumerate() {
            let c = g.cell(i);
            assert_eq!(
                costs.distance_m(c).to_bits(),
                d.to_bits(),
                "frame {frame}, cell {c:?}"
            );
        }
        assert_eq!(costs.costs(), m.inflate(&params).costs(), "frame {frame}");
    });
    assert!(flips > 200, "the frames must flip cells both ways: {flips}");
}

#[test]
fn windowed_cost_updates_equal_full_transforms_within_the_horizon() {
    // As above with a distance horizon: the distances within it equal the full
    // transform's bit for bit, those beyond are infinite, the costs equal a fresh grid's.
    // The horizon, sqrt(20.5) cells, lies between squared cell distances (integers), so
    // the reference cut below is unambiguous.
    let params = InflationParams {
        robot_radius_m: 0.06,
        inflation_radius_m: 0.15,
        cost_scaling_per_m: 5.0,
    };
    let horizon_cells2 = 20.5_f64;
    let mut costs: Option<CostGrid> = None;
    let mut beyond = 0;
    random_frames(120, |m, frame| {
        let g = *m.geometry();
        let costs = costs.get_or_insert_with(|| {
            CostGrid::with_distance_horizon(g, horizon_cells2.sqrt() * g.resolution_m)
        });
        costs.update(m, &params);
        for (i, d) in m.distance_transform().iter().enumerate() {
            let c = g.cell(i);
            let expected = if (d / g.resolution_m).powi(2) <= horizon_cells2 {
                *d
            } else {
                beyond += 1;
                f64::INFINITY
            };
            assert_eq!(
                costs.distance_m(c).to_bits(),
                expected.to_bits(),
                "frame {frame}, cell {c:?}: {d}"
            );
        }
        assert_eq!(costs.costs(), m.inflate(&params).costs(), "frame {frame}");
    });
    assert!(
        beyond > 10_000,
        "most cells lie beyond the horizon: {beyond}"
    );
}

#[test]
fn the_clearance_stays_above_the_limit_within_the_safe_radius() {
    let mut state = 0x2545_f491_4f6c_dd1du64;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut m = GridMap::new([-0.7, 0.3], 0.05, 40, 30).expect("valid grid");
    for _ in 0..25 {
        let (ix, iy) = ((next() * 40.0) as usize, (next() * 30.0) as usize);
        m.set_obstacle(Cell { ix, iy });
    }
    m.set_obstacle_rect_m([0.1, 0.8], [0.4, 1.1]);
    let small = InflationParams {
        robot_radius_m: 0.05,
        inflation_radius_m: 0.1,
        cost_scaling_per_m: 5.0,
    };
    let mut horizon = CostGrid::with_distance_horizon(*m.geometry(), 0.3);
    horizon.update(&m, &small);
    let (mut checked, mut wide) = (0, 0);
    for costs in [m.inflate(&small), horizon] {
        for _ in 0..3000 {
            let p = [-0.75 + 2.1 * next(), 0.25 + 1.6 * next()];
            let c = costs.clearance_m(p);
            for limit in [0.0, 0.02, 0.05, 0.1, 0.2] {
                let r = costs.clearance_safe_radius_m(p, c, limit);
                assert!(r >= 0.0);
                if c < limit {
                    assert_eq!(r, 0.0, "{p:?}");
                }
                if r == 0.0 {
                    continue;
                }
                wide += usize::from(r > 0.1);
                for k in 0..24 {
                    let a = std::f64::consts::TAU * next();
                    // Half the samples on the circle itself.
                    let d = if k % 2 == 0 { r } else { r * next() };
                    let q = [p[0] + d * a.cos(), p[1] + d * a.sin()];
                    let cq = costs.clearance_m(q);
                    assert!(
                        cq >= limit,
                        "{q:?}: {cq} < {limit} within {r} of {p:?} ({c})"
                    );
                    checked += 1;
                }
            }
        }
    }
    assert!(
        checked > 100_000 && wide > 1000,
        "checked {checked}, wide {wide}"
    );
    let free = CostGrid::new(*m.geometry());
    assert_eq!(free.clearance_safe_radius_m([f64::NAN, 0.5], 0.0, 0.0), 0.0);
    // Nothing to hit: the radius reaches the grid's edge and no farther.
    let r = free.clearance_safe_radius_m([0.3, 1.05], f64::INFINITY, 0.1);
    assert!((r - 0.75).abs() < 1e-6, "{r}");
}

#[test]
fn forgetting_obstacles_keeps_floor_evidence() {
    let mut m = map(3, 1);
    m.fuse_observation(&[0.9, 0.2, 0.6]).expect("sizes match");
    m.forget_obstacles();
    let p = |ix| m.probability(Cell { ix, iy: 0 });
    assert!((p(0) - 0.5).abs() < 1e-6, "an obstacle turns unknown");
    assert!((p(1) - 0.2).abs() < 1e-5, "floor stays floor");
    assert!((p(2) - 0.5).abs() < 1e-6, "weak obstacle evidence goes too");
}

#[test]
fn an_obstacle_within_a_radius_is_found_by_cell_centres() {
    // 10 x 10 cells of 0.1 m from the origin; one obstacle at cell (5, 5), centre (0.55, 0.55).
    let mut m = GridMap::new([0.0, 0.0], 0.1, 10, 10).expect("valid");
    m.set_obstacle(Cell { ix: 5, iy: 5 });
    assert!(m.any_obstacle_within([0.55, 0.55], 0.0));
    assert!(m.any_obstacle_within([0.25, 0.55], 0.31));
    assert!(!m.any_obstacle_within([0.25, 0.55], 0.29));
    assert!(
        !m.any_obstacle_within([-5.0, -5.0], 1.0),
        "far outside the grid"
    );
    assert!(
        m.any_obstacle_within([1.5, 0.55], 0.96),
        "from outside the grid"
    );
    assert!(!m.any_obstacle_within([f64::NAN, 0.5], 1.0));
}
