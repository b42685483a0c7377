//! The "improved A*" post-processing: prune, smooth, resample.
//!
//! Input: a raw A* [`Path`] (cell centres) and the [`CostGrid`] it was planned on.
//! Output: a [`Path`] with points every `spacing_m`, never in a cell the robot's centre must
//! not enter, no longer than the raw path by more than the corner rounding, and with small
//! heading changes between segments.
//!
//! Binary-SegNet Section 4.4 (Figure 13) "adjust\[s\] the path points on the original A* path
//! to the improved smoothed A* path" so that "the trajectory created after smoothing still
//! ensures ... the shortest path, and the change in steering angle is minimal"; IRDC-Net
//! Section 4.3 asks for the same smoothness. The papers do not give the smoother, so this
//! one is stated here:
//!
//! 1. **Line-of-sight pruning.** From each kept node, jump to the furthest later node that
//!    the straight segment reaches without touching an inscribed cell *and* without costing
//!    more (length times [`crate::grid::safety_cost_per_m`], integrated exactly over the
//!    cells crossed) than the raw path between the two. The second condition keeps the
//!    safety margin A* bought: a shortcut may not hug an obstacle the raw path avoided.
//! 2. **Gradient-descent smoothing** (Thrun's "path smoothing", as in Dolgov et al. 2010 for
//!    hybrid A*) of the pruned polyline resampled at `spacing_m`: each interior point moves
//!    by `data_weight * (anchor - y) + smooth_weight * (y_prev + y_next - 2 y)`, Gauss-Seidel
//!    in index order. A move is rejected when either adjacent segment would touch an
//!    inscribed cell, so the path stays collision-free at every iteration.
//! 3. **Resampling** of the smoothed polyline at `spacing_m` (the points lie on its
//!    segments, which step 2 checked).

use serde::{Deserialize, Serialize};

use crate::astar::Path;
use crate::grid::CostGrid;

/// Tuning of [`PathSmoother`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SmoothingParams {
    /// Safety weight used to price shortcuts; use the A* value (default 2.0).
    pub safety_weight: f64,
    /// Distance between output points, metres (default 0.05, one cell of the papers'
    /// 200 x 200 grids over 10 m).
    pub spacing_m: f64,
    /// Pull of each point back to its pruned-path anchor, per iteration (default 0.1).
    pub data_weight: f64,
    /// Pull of each point towards its neighbours' midpoint, per iteration (default 0.3).
    pub smooth_weight: f64,
    /// Most gradient iterations (default 200).
    pub iterations: usize,
    /// Stop iterating when the points moved less than this in total, metres (default 1e-4).
    pub tolerance_m: f64,
}

impl Default for SmoothingParams {
    fn default() -> Self {
        Self {
            safety_weight: 2.0,
            spacing_m: 0.05,
            data_weight: 0.1,
            smooth_weight: 0.3,
            iterations: 200,
            tolerance_m: 1e-4,
        }
    }
}

/// The smoother with reusable buffers (replanning allocates only the returned path; the
/// `_into` forms reuse the caller's and allocate nothing once the buffers have grown).
#[derive(Clone, Debug, Default)]
pub struct PathSmoother {
    /// Tuning.
    pub params: SmoothingParams,
    cumulative: Vec<f64>,
    pruned: Vec<[f64; 2]>,
    anchor: Vec<[f64; 2]>,
    work: Vec<[f64; 2]>,
}

impl PathSmoother {
    /// A smoother with the given tuning.
    pub fn new(params: SmoothingParams) -> Self {
        Self {
            params,
            ..Self::default()
        }
    }

    /// Step 1 only: the line-of-sight pruned polyline (first and last points kept).
    pub fn prune(&mut self, grid: &CostGrid, raw: &Path) -> Path {
        let mut out = Path::default();
        self.prune_into(grid, raw, &mut out);
        out
    }

    /// [`Self::prune`] into `out`, reusing its buffer.
    pub fn prune_into(&mut self, grid: &CostGrid, raw: &Path, out: &mut Path) {
        self.prune_into_buffer(grid, raw);
        out.points_m.clone_from(&self.pruned);
    }

    /// All three steps: prune, smooth, resample.
    pub fn smooth(&mut self, grid: &CostGrid, raw: &Path) -> Path {
        let mut out = Path::default();
        self.smooth_into(grid, raw, &mut out);
        out
    }

    /// [`Self::smooth`] into `out`, reusing its buffer.
    pub fn smooth_into(&mut self, grid: &CostGrid, raw: &Path, out: &mut Path) {
        self.prune_into_buffer(grid, raw);
        let spacing = self.spacing_m();
        resample_into(&self.pruned, spacing, &mut self.anchor);
        self.work.clear();
        self.work.extend_from_slice(&self.anchor);
        self.gradient_smooth(grid);
        resample_into(&self.work, spacing, &mut out.points_m);
    }

    /// Output spacing, with a floor so a bad parameter cannot explode the point count.
    fn spacing_m(&self) -> f64 {
        let s = self.params.spacing_m;
        if s.is_finite() && s > 1e-3 { s } else { 0.05 }
    }

    fn prune_into_buffer(&mut self, grid: &CostGrid, raw: &Path) {
        let points = &raw.points_m;
        let w = self.params.safety_weight;
        self.pruned.clear();
        if points.len() < 3 {
            self.pruned.extend_from_slice(points);
            return;
        }
        // Cost of the raw path from its start to each node, the yardstick for shortcuts.
        self.cumulative.clear();
        self.cumulative.push(0.0);
        for pair in points.windows(2) {
            let c = grid
                .segment_cost(pair[0], pair[1], w)
                .unwrap_or(f64::INFINITY);
            let total = self.cumulative.last().copied().unwrap_or(0.0) + c;
            self.cumulative.push(total);
        }
        let mut i = 0;
        self.pruned.push(points[0]);
        while i + 1 < points.len() {
            let mut j = i + 1;
            for k in i + 2..points.len() {
                let raw_cost = self.cumulative[k] - self.cumulative[i];
                match grid.segment_cost(points[i], points[k], w) {
                    // NaN (inf - inf) fails the comparison: no shortcut over a bad stretch.
                    Some(c) if c <= raw_cost * (1.0 + 1e-9) => j = k,
                    _ => break,
                }
            }
            self.pruned.push(points[j]);
            i = j;
        }
    }

    fn gradient_smooth(&mut self, grid: &CostGrid) {
        let p = &self.params;
        let (a, b, w) = (p.data_weight, p.smooth_weight, p.safety_weight);
        let y = &mut self.work;
        let n = y.len();
        if n < 3 || !(a.is_finite() && b.is_finite()) {
            return;
        }
        for _ in 0..p.iterations {
            let mut moved = 0.0;
            for i in 1..n - 1 {
                let mut next = y[i];
                for axis in 0..2 {
                    next[axis] += a * (self.anchor[i][axis] - y[i][axis])
                        + b * (y[i - 1][axis] + y[i + 1][axis] - 2.0 * y[i][axis]);
                }
                let clear = grid.segment_cost(y[i - 1], next, w).is_some()
                    && grid.segment_cost(next, y[i + 1], w).is_some();
                if clear {
                    moved += (next[0] - y[i][0]).hypot(next[1] - y[i][1]);
                    y[i] = next;
                }
            }
            if moved < p.tolerance_m {
                break;
            }
        }
    }
}

/// Points along the polyline every `spacing_m` of arc length, starting with its first point
/// and always ending with its last (the final gap may be shorter). Writes into `out`.
pub fn resample_into(points: &[[f64; 2]], spacing_m: f64, out: &mut Vec<[f64; 2]>) {
    out.clear();
    let Some(&first) = points.first() else {
        return;
    };
    out.push(first);
    // Distance still to travel along the polyline before the next emitted point.
    let mut to_next = spacing_m;
    for pair in points.windows(2) {
        let (a, b) = (pair[0], pair[1]);
        let length = (b[0] - a[0]).hypot(b[1] - a[1]);
        let mut along = 0.0;
        while length - along >= to_next {
            along += to_next;
            let t = along / length;
            out.push([a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]);
            to_next = spacing_m;
        }
        to_next -= length - along;
    }
    let last = points[points.len() - 1];
    let end = out[out.len() - 1];
    if (end[0] - last[0]).hypot(end[1] - last[1]) > 1e-9 {
        out.push(last);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::{Cell, GridMap, InflationParams};

    #[test]
    fn resampling_keeps_the_ends_and_the_spacing() {
        let mut out = Vec::new();
        resample_into(&[[0.0, 0.0], [0.25, 0.0], [0.25, 0.33]], 0.1, &mut out);
        assert_eq!(out.first(), Some(&[0.0, 0.0]));
        assert_eq!(out.last(), Some(&[0.25, 0.33]));
        assert_eq!(out.len(), 7, "0.58 m at 0.1 m: six steps plus the end");
        for pair in out.windows(2).take(5) {
            let d = (pair[1][0] - pair[0][0]).hypot(pair[1][1] - pair[0][1]);
            assert!(d <= 0.1 + 1e-12, "chord never exceeds the spacing: {d}");
        }
        assert!((out[1][0] - 0.1).abs() < 1e-12 && (out[3][1] - 0.05).abs() < 1e-12);
    }

    #[test]
    fn pruning_a_staircase_in_free_space_leaves_the_ends() {
        let map = GridMap::new([0.0, 0.0], 0.1, 20, 20).expect("valid grid");
        let costs = map.inflate(&InflationParams::default());
        let raw = Path {
            points_m: vec![
                [0.05, 0.05],
                [0.15, 0.05],
                [0.25, 0.15],
                [0.35, 0.15],
                [0.45, 0.25],
            ],
        };
        let pruned = PathSmoother::default().prune(&costs, &raw);
        assert_eq!(pruned.points_m, vec![[0.05, 0.05], [0.45, 0.25]]);
    }

    #[test]
    fn pruning_refuses_a_shortcut_through_the_safety_band() {
        let mut map = GridMap::new([0.0, 0.0], 0.1, 30, 30).expect("valid grid");
        map.set_obstacle(Cell { ix: 15, iy: 12 });
        let costs = map.inflate(&InflationParams::default());
        // A detour above the obstacle's band; the straight chord passes 0.3 m from it.
        let raw = Path {
            points_m: vec![[0.55, 1.55], [1.55, 2.15], [2.55, 1.55]],
        };
        let mut smoother = PathSmoother::default();
        assert_eq!(smoother.prune(&costs, &raw).points_m.len(), 3);
        smoother.params.safety_weight = 0.0;
        assert_eq!(
            smoother.prune(&costs, &raw).points_m.len(),
            2,
            "length alone"
        );
    }
}
