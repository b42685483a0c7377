//! The inflated cost grid (ROS costmap_2d's inflation layer).

use serde::{Deserialize, Serialize};

use super::*;

/// Tuning of the inflation that turns obstacles into a cost grid (ROS `costmap_2d`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct InflationParams {
    /// Robot disc radius, metres: cells nearer an obstacle get [`INSCRIBED_COST`]
    /// (default 0.2).
    pub robot_radius_m: f64,
    /// Safety band outer radius, metres: beyond it the cost is 0 (default 0.6).
    pub inflation_radius_m: f64,
    /// Decay rate of the safety cost with distance beyond the robot radius, 1/m
    /// (default 5.0: the cost halves every 0.14 m).
    pub cost_scaling_per_m: f64,
}

impl Default for InflationParams {
    fn default() -> Self {
        Self {
            robot_radius_m: 0.2,
            inflation_radius_m: 0.6,
            cost_scaling_per_m: 5.0,
        }
    }
}

/// Per-cell traversal cost and obstacle distance, derived from a [`GridMap`].
#[derive(Clone, Debug, Serialize)]
pub struct CostGrid {
    geometry: GridGeometry,
    costs: Vec<u8>,
    distance_m: Vec<f64>,
    #[serde(skip)]
    edt: IncrementalEdt,
    /// The inflation the costs were computed with (`None` before the first update).
    #[serde(skip)]
    inflation: Option<InflationParams>,
    /// Distances beyond this are not needed (see [`CostGrid::with_distance_horizon`]).
    #[serde(skip)]
    horizon_m: Option<f64>,
    /// [`CostGrid::clearance_m`] is exact below this and at least this elsewhere: the
    /// horizon the last update used minus two cells (infinite without a horizon).
    #[serde(skip)]
    exact_below_m: f64,
}

/// Per-metre step weight of a cell: `1 + safety_weight * cost / 252`. A* and the path
/// smoother integrate it along the path, so with weight 1 a metre through the highest
/// safety cost counts as two metres of free floor.
pub fn safety_cost_per_m(cost: u8, safety_weight: f64) -> f64 {
    1.0 + safety_weight * f64::from(cost) / f64::from(MAX_SAFETY_COST)
}

/// The cost of a cell at centre distance `d` metres from the nearest obstacle.
fn inflated_cost(d: f64, params: &InflationParams) -> u8 {
    if d <= 0.0 {
        LETHAL_COST
    } else if d <= params.robot_radius_m {
        INSCRIBED_COST
    } else if d <= params.inflation_radius_m {
        let decay = (-params.cost_scaling_per_m * (d - params.robot_radius_m)).exp();
        (f64::from(MAX_SAFETY_COST) * decay)
            .round()
            .clamp(0.0, 252.0) as u8
    } else {
        0
    }
}

impl CostGrid {
    /// An all-free cost grid (no obstacle, infinite clearance).
    pub fn new(geometry: GridGeometry) -> Self {
        Self {
            geometry,
            costs: vec![0; geometry.len()],
            distance_m: vec![f64::INFINITY; geometry.len()],
            edt: IncrementalEdt::default(),
            inflation: None,
            horizon_m: None,
            exact_below_m: f64::INFINITY,
        }
    }

    /// An all-free cost grid whose distances are exact only out to `horizon_m` (at least
    /// the inflation radius, so costs are unaffected): farther cells get infinity, which
    /// lets [`CostGrid::update`] recompute only the neighbourhood of the cells that changed.
    /// [`CostGrid::clearance_m`] is then exact wherever its exact value is below
    /// `horizon_m - 2 * resolution` and at least that elsewhere (the distances are
    /// 1-Lipschitz, so the four cells it interpolates are all within 1.5 cells of each
    /// other). For consumers that only compare clearances with thresholds below that,
    /// such as [`crate::DwaParams::clearance_horizon_m`].
    pub fn with_distance_horizon(geometry: GridGeometry, horizon_m: f64) -> Self {
        Self {
            horizon_m: Some(horizon_m),
            ..Self::new(geometry)
        }
    }

    /// Recomputes costs and distances from a map, reusing this grid's buffers (no
    /// allocation when the geometry is unchanged). Cost of a cell at centre distance `d`
    /// from the nearest obstacle: lethal at 0, inscribed up to the robot radius,
    /// `252 * exp(-k (d - r))` up to the inflation radius, 0 beyond.
    ///
    /// Incremental: only the cells whose distances changed since the last update (see
    /// [`IncrementalEdt`]) are recomputed, so an update after a frame that flipped no
    /// cell costs one pass over the occupancy; the costs are bit-identical to a fresh
    /// grid's ([`GridMap::inflate`]), and so are the distances within the horizon.
    pub fn update(&mut self, map: &GridMap, params: &InflationParams) {
        self.geometry = *map.geometry();
        let (log_odds, threshold) = (map.log_odds(), map.occupied_log_odds());
        // One cell beyond the inflation radius, so no cost depends on a dropped distance.
        let horizon_m = self
            .horizon_m
            .map(|h| h.max(params.inflation_radius_m + self.geometry.resolution_m));
        self.edt.update(
            &self.geometry,
            horizon_m,
            |i| log_odds[i] > threshold,
            &mut self.distance_m,
        );
        self.exact_below_m =
            horizon_m.map_or(f64::INFINITY, |h| h - 2.0 * self.geometry.resolution_m);
        let w = self.geometry.width;
        self.costs.resize(self.geometry.len(), 0);
        if self.inflation.as_ref() != Some(params) {
            for (cost, &d) in self.costs.iter_mut().zip(&self.distance_m) {
                *cost = inflated_cost(d, params);
            }
            self.inflation = Some(params.clone());
            return;
        }
        for (col, rows) in self.edt.changed_rows() {
            for y in rows {
                let i = y * w + col;
                self.costs[i] = inflated_cost(self.distance_m[i], params);
            }
        }
    }

    /// Placement and size.
    pub fn geometry(&self) -> &GridGeometry {
        &self.geometry
    }

    /// Costs, row-major (for rendering and recording).
    pub fn costs(&self) -> &[u8] {
        &self.costs
    }

    /// Cost of a cell; [`LETHAL_COST`] outside the grid.
    pub fn cost(&self, cell: Cell) -> u8 {
        if self.geometry.contains(cell) {
            self.costs[self.geometry.index(cell)]
        } else {
            LETHAL_COST
        }
    }

    /// Whether the robot's centre may occupy a cell (inside and below [`INSCRIBED_COST`]).
    pub fn is_traversable(&self, cell: Cell) -> bool {
        self.cost(cell) < INSCRIBED_COST
    }

    /// Centre distance from a cell to the nearest obstacle cell, metres (0 outside).
    pub fn distance_m(&self, cell: Cell) -> f64 {
        if self.geometry.contains(cell) {
            self.distance_m[self.geometry.index(cell)]
        } else {
            0.0
        }
    }

    /// Approximate distance from a world point to the nearest obstacle cell's boundary,
    /// metres: the bilinear interpolation of the centre distances minus half a cell
    /// (exact next to an axis-aligned obstacle face). 0 outside the grid.
    pub fn clearance_m(&self, point_m: [f64; 2]) -> f64 {
        let g = &self.geometry;
        // Cell coordinates, computed as `world_to_cell` computes them (the DWA calls this
        // some 20 000 times a step, so the division and the test are done once).
        let qx = (point_m[0] - g.origin_m[0]) / g.resolution_m;
        let qy = (point_m[1] - g.origin_m[1]) / g.resolution_m;
        // NaN fails every comparison, so it lands outside too.
        let inside = qx >= 0.0 && qy >= 0.0 && qx < g.width as f64 && qy < g.height as f64;
        if !inside {
            return 0.0;
        }
        let (fx, fy) = (qx - 0.5, qy - 0.5);
        // floor(f) clamped to [0, n - 1], for f >= -0.5: 0 up to f = 0, else the truncation
        // (a conversion, where `floor` is a libm call on baseline x86-64).
        let lower = |f: f64, n: usize| if f > 0.0 { (f as usize).min(n - 1) } else { 0 };
        let (ix, iy) = (lower(fx, g.width), lower(fy, g.height));
        let (x0, y0) = (ix as f64, iy as f64);
        let (ix1, iy1) = ((ix + 1).min(g.width - 1), (iy + 1).min(g.height - 1));
        let (tx, ty) = ((fx - x0).clamp(0.0, 1.0), (fy - y0).clamp(0.0, 1.0));
        let d = |ix, iy| self.distance_m[iy * g.width + ix];
        let (d00, d10, d01, d11) = (d(ix, iy), d(ix1, iy), d(ix, iy1), d(ix1, iy1));
        if !(d00.is_finite() && d10.is_finite() && d01.is_finite() && d11.is_finite()) {
            return d00.min(d10).min(d01).min(d11).max(0.0);
        }
        let top = d00 + (d10 - d00) * tx;
        let bottom = d01 + (d11 - d01) * tx;
        (top + (bottom - top) * ty - 0.5 * g.resolution_m).max(0.0)
    }

    /// A radius around `point_m` within which [`CostGrid::clearance_m`] is at least
    /// `limit_m` everywhere, given `clearance = self.clearance_m(point_m)`: 0 when there
    /// is none. The DWA's rollouts skip the clearance checks of points closer than this
    /// to the last one checked.
    ///
    /// Why it holds: the obstacle distances at cell centres are 1-Lipschitz, so their
    /// bilinear interpolation is sqrt(2)-Lipschitz (each partial derivative is at most 1);
    /// beyond the horizon the clearance is only known to be at least `exact_below`, so
    /// `clearance(q) >= min(exact(q), exact_below)` and `exact(point) >= min(clearance,
    /// exact_below)`. The radius is `(min(clearance, exact_below) - limit) / 1.5` (1.5 >
    /// sqrt(2), a margin for rounding), and no farther than the grid's edge, outside of
    /// which the clearance is 0.
    pub fn clearance_safe_radius_m(&self, point_m: [f64; 2], clearance: f64, limit_m: f64) -> f64 {
        let g = &self.geometry;
        let qx = (point_m[0] - g.origin_m[0]) / g.resolution_m;
        let qy = (point_m[1] - g.origin_m[1]) / g.resolution_m;
        let edge_cells = qx
            .min(g.width as f64 - qx)
            .min(qy)
            .min(g.height as f64 - qy);
        let edge_m = edge_cells * g.resolution_m - 1e-9;
        let reach_m = (clearance.min(self.exact_below_m) - limit_m) / 1.5 - 1e-9;
        // NaN anywhere gives 0: every comparison with it fails.
        let r = reach_m.min(edge_m);
        if r > 0.0 { r } else { 0.0 }
    }

    /// Integrated cost of the straight segment `a -> b`: the sum over every cell it passes
    /// through (Amanatides-Woo traversal, so no cell is skipped, corners included) of the
    /// length inside the cell times [`safety_cost_per_m`]. `None` when the segment leaves
    /// the grid or touches a cell the robot's centre must not enter.
    pub fn segment_cost(&self, a: [f64; 2], b: [f64; 2], safety_weight: f64) -> Option<f64> {
        let g = &self.geometry;
        let start = g.world_to_cell(a)?;
        let end = g.world_to_cell(b)?;
        let length = (b[0] - a[0]).hypot(b[1] - a[1]);
        let (mut ix, mut iy) = (start.ix as i64, start.iy as i64);
        let axis = |p: f64, q: f64, o: f64, i: i64| {
            let d = q - p;
            if d.abs() < 1e-15 {
                return (0, f64::INFINITY, f64::INFINITY);
            }
            let step = if d > 0.0 { 1 } else { -1 };
            let edge = o + (i + i64::from(d > 0.0)) as f64 * g.resolution_m;
            (step, (edge - p) / d, g.resolution_m / d.abs())
        };
        let (sx, mut tmx, tdx) = axis(a[0], b[0], g.origin_m[0], ix);
        let (sy, mut tmy, tdy) = axis(a[1], b[1], g.origin_m[1], iy);
        let (mut t, mut total) = (0.0_f64, 0.0);
        let max_steps = start.ix.abs_diff(end.ix) + start.iy.abs_diff(end.iy) + 1;
        for _ in 0..=max_steps {
            let cost = self.cost(Cell {
                ix: ix as usize,
                iy: iy as usize,
            });
            if cost >= INSCRIBED_COST {
                return None;
            }
            let done = ix == end.ix as i64 && iy == end.iy as i64;
            let t_next = if done { 1.0 } else { tmx.min(tmy).min(1.0) };
            total += (t_next - t).max(0.0) * length * safety_cost_per_m(cost, safety_weight);
            if done {
                return Some(total);
            }
            t = t_next;
            if tmx < tmy {
                (ix, tmx) = (ix + sx, tmx + tdx);
            } else {
                (iy, tmy) = (iy + sy, tmy + tdy);
            }
            if ix < 0 || iy < 0 {
                return None;
            }
        }
        // Rounding stopped the walk short of the end cell: check that cell too.
        (self.cost(end) < INSCRIBED_COST).then_some(total)
    }
}
