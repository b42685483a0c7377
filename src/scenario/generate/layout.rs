//! Floor plans as unions of axis-aligned rectangles on a 5 cm grid: the inside cells, the
//! walls along the boundary, and a clearance grid for placing things and checking paths.

/// Grid step of floor plans, metres.
pub const CELL_M: f64 = 0.05;

/// Outside cells around a plan's rooms (so that clearances from the outer walls are
/// measured like any other).
pub const PAD: i32 = 12;

/// An axis-aligned rectangle, in grid cells: `[x0, x1) x [y0, y1)`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Rect {
    /// First column.
    pub x0: i32,
    /// First row.
    pub y0: i32,
    /// One past the last column.
    pub x1: i32,
    /// One past the last row.
    pub y1: i32,
}

impl Rect {
    /// `w x h` cells with the lower-left corner at `(x, y)`.
    pub fn new(x: i32, y: i32, w: i32, h: i32) -> Self {
        Self {
            x0: x,
            y0: y,
            x1: x + w,
            y1: y + h,
        }
    }
}

/// A floor plan: the inside cells of a union of rectangles, with the world position of
/// cell (0, 0)'s corner chosen so the plan's bounding box is centred on the origin.
#[derive(Clone, Debug)]
pub struct Plan {
    /// Columns.
    pub nx: usize,
    /// Rows.
    pub ny: usize,
    /// Row-major: true inside the rooms.
    pub inside: Vec<bool>,
    /// World (x, y) of the grid's lower-left corner, metres.
    pub origin_m: [f64; 2],
}

impl Plan {
    /// The plan of the union of `rects` (at least one), on a grid with a border of
    /// [`PAD`] outside cells all round.
    pub fn of(rects: &[Rect]) -> Self {
        let x0 = rects.iter().map(|r| r.x0).min().unwrap_or(0) - PAD;
        let y0 = rects.iter().map(|r| r.y0).min().unwrap_or(0) - PAD;
        let x1 = rects.iter().map(|r| r.x1).max().unwrap_or(1) + PAD;
        let y1 = rects.iter().map(|r| r.y1).max().unwrap_or(1) + PAD;
        let (nx, ny) = ((x1 - x0) as usize, (y1 - y0) as usize);
        let mut inside = vec![false; nx * ny];
        for r in rects {
            for y in r.y0..r.y1 {
                for x in r.x0..r.x1 {
                    inside[(y - y0) as usize * nx + (x - x0) as usize] = true;
                }
            }
        }
        Self {
            nx,
            ny,
            inside,
            origin_m: [-0.5 * nx as f64 * CELL_M, -0.5 * ny as f64 * CELL_M],
        }
    }

    /// Whether cell `(x, y)` is inside (false off the grid).
    pub fn is_inside(&self, x: i64, y: i64) -> bool {
        x >= 0
            && y >= 0
            && (x as usize) < self.nx
            && (y as usize) < self.ny
            && self.inside[y as usize * self.nx + x as usize]
    }

    /// World (x, y) of grid corner `(x, y)`, metres.
    pub fn corner_m(&self, x: i64, y: i64) -> [f64; 2] {
        [
            self.origin_m[0] + x as f64 * CELL_M,
            self.origin_m[1] + y as f64 * CELL_M,
        ]
    }

    /// World (x, y) of the centre of cell `(x, y)`, metres.
    pub fn centre_m(&self, x: usize, y: usize) -> [f64; 2] {
        self.corner_m(x as i64, y as i64).map(|c| c + 0.5 * CELL_M)
    }

    /// Size of the rooms' bounding box, metres.
    pub fn size_m(&self) -> [f64; 2] {
        let pad = 2 * PAD as usize;
        [
            (self.nx - pad) as f64 * CELL_M,
            (self.ny - pad) as f64 * CELL_M,
        ]
    }

    /// Inside area, square metres.
    pub fn area_m2(&self) -> f64 {
        self.inside.iter().filter(|&&i| i).count() as f64 * CELL_M * CELL_M
    }

    /// The boundary between inside and outside as maximal straight segments (world
    /// metres), each running along grid lines: horizontal ones first, bottom to top, then
    /// vertical ones, left to right.
    pub fn boundary_segments(&self) -> Vec<([f64; 2], [f64; 2])> {
        let mut out = Vec::new();
        // Horizontal grid line y between rows y-1 and y.
        for y in 0..=self.ny as i64 {
            let mut run: Option<i64> = None;
            for x in 0..=self.nx as i64 {
                let edge = x < self.nx as i64 && self.is_inside(x, y - 1) != self.is_inside(x, y);
                match (edge, run) {
                    (true, None) => run = Some(x),
                    (false, Some(start)) => {
                        out.push((self.corner_m(start, y), self.corner_m(x, y)));
                        run = None;
                    }
                    _ => {}
                }
            }
        }
        for x in 0..=self.nx as i64 {
            let mut run: Option<i64> = None;
            for y in 0..=self.ny as i64 {
                let edge = y < self.ny as i64 && self.is_inside(x - 1, y) != self.is_inside(x, y);
                match (edge, run) {
                    (true, None) => run = Some(y),
                    (false, Some(start)) => {
                        out.push((self.corner_m(x, start), self.corner_m(x, y)));
                        run = None;
                    }
                    _ => {}
                }
            }
        }
        out
    }
}

/// Occupancy of a plan's cells for placement and path checks: walls (everything outside)
/// and the footprints of what was placed.
#[derive(Clone, Debug)]
pub struct Occupancy {
    /// Columns.
    pub nx: usize,
    /// Rows.
    pub ny: usize,
    /// Row-major: true where something stands (or outside the rooms).
    pub blocked: Vec<bool>,
    origin_m: [f64; 2],
}

impl Occupancy {
    /// Outside the rooms blocked, and a band of `wall_half_m` inside every wall.
    pub fn of(plan: &Plan, wall_half_m: f64) -> Self {
        let mut o = Self {
            nx: plan.nx,
            ny: plan.ny,
            blocked: plan.inside.iter().map(|i| !i).collect(),
            origin_m: plan.origin_m,
        };
        let outside = o.blocked.clone();
        o.blocked = o.dilated_from(&outside, wall_half_m);
        o
    }

    /// Cell of world point `p`, if on the grid.
    pub fn cell_of(&self, p: [f64; 2]) -> Option<(usize, usize)> {
        let x = ((p[0] - self.origin_m[0]) / CELL_M).floor();
        let y = ((p[1] - self.origin_m[1]) / CELL_M).floor();
        (x >= 0.0 && y >= 0.0 && (x as usize) < self.nx && (y as usize) < self.ny)
            .then_some((x as usize, y as usize))
    }

    /// World centre of cell `(x, y)`.
    pub fn centre_m(&self, x: usize, y: usize) -> [f64; 2] {
        [
            self.origin_m[0] + (x as f64 + 0.5) * CELL_M,
            self.origin_m[1] + (y as f64 + 0.5) * CELL_M,
        ]
    }

    /// Marks every cell whose centre is inside `shape` (a footprint in world metres).
    pub fn mark(&mut self, shape: &Footprint) {
        for y in 0..self.ny {
            for x in 0..self.nx {
                if shape.contains(self.centre_m(x, y), 0.0) {
                    self.blocked[y * self.nx + x] = true;
                }
            }
        }
    }

    /// Whether `shape` grown by `margin_m` touches a blocked cell or leaves the grid.
    pub fn collides(&self, shape: &Footprint, margin_m: f64) -> bool {
        let [lo, hi] = shape.bounds(margin_m + CELL_M);
        let (Some((x0, y0)), Some((x1, y1))) = (self.cell_of(lo), self.cell_of(hi)) else {
            return true;
        };
        (y0..=y1).any(|y| {
            (x0..=x1).any(|x| {
                self.blocked[y * self.nx + x] && shape.contains(self.centre_m(x, y), margin_m)
            })
        })
    }

    /// `blocked` grown by `radius_m` (every cell within it of a blocked cell's centre).
    pub fn dilated(&self, radius_m: f64) -> Vec<bool> {
        self.dilated_from(&self.blocked, radius_m)
    }

    fn dilated_from(&self, source: &[bool], radius_m: f64) -> Vec<bool> {
        let r = (radius_m / CELL_M).ceil() as i64;
        let r2 = (radius_m / CELL_M) * (radius_m / CELL_M);
        let mut out = source.to_vec();
        for y in 0..self.ny as i64 {
            for x in 0..self.nx as i64 {
                if !source[y as usize * self.nx + x as usize] {
                    continue;
                }
                for dy in -r..=r {
                    for dx in -r..=r {
                        let (u, v) = (x + dx, y + dy);
                        if (dx * dx + dy * dy) as f64 <= r2
                            && u >= 0
                            && v >= 0
                            && (u as usize) < self.nx
                            && (v as usize) < self.ny
                        {
                            out[v as usize * self.nx + u as usize] = true;
                        }
                    }
                }
            }
        }
        out
    }

    /// The cells reachable from `start` through free cells of `free` (4-connected).
    pub fn reachable(&self, free: &[bool], start: (usize, usize)) -> Vec<bool> {
        let mut seen = vec![false; free.len()];
        let i0 = start.1 * self.nx + start.0;
        if !free[i0] {
            return seen;
        }
        let mut queue = std::collections::VecDeque::from([i0]);
        seen[i0] = true;
        while let Some(i) = queue.pop_front() {
            let (x, y) = (i % self.nx, i / self.nx);
            let mut visit = |j: usize| {
                if free[j] && !seen[j] {
                    seen[j] = true;
                    queue.push_back(j);
                }
            };
            if x > 0 {
                visit(i - 1);
            }
            if x + 1 < self.nx {
                visit(i + 1);
            }
            if y > 0 {
                visit(i - self.nx);
            }
            if y + 1 < self.ny {
                visit(i + self.nx);
            }
        }
        seen
    }
}

/// What an object covers on the floor.
#[derive(Clone, Debug, PartialEq)]
pub enum Footprint {
    /// A disc.
    Disc {
        /// Centre, metres.
        centre: [f64; 2],
        /// Radius, metres.
        radius: f64,
    },
    /// A rectangle turned by `yaw` about its centre.
    Rect {
        /// Centre, metres.
        centre: [f64; 2],
        /// Half sizes along its own axes, metres.
        half: [f64; 2],
        /// Turn, radians.
        yaw: f64,
    },
}

impl Footprint {
    /// Whether `p` lies within `margin` of the footprint.
    pub fn contains(&self, p: [f64; 2], margin: f64) -> bool {
        match self {
            Footprint::Disc { centre, radius } => {
                (p[0] - centre[0]).hypot(p[1] - centre[1]) <= radius + margin
            }
            Footprint::Rect { centre, half, yaw } => {
                let (s, c) = yaw.sin_cos();
                let (dx, dy) = (p[0] - centre[0], p[1] - centre[1]);
                let (u, v) = (c * dx + s * dy, -s * dx + c * dy);
                let (ex, ey) = ((u.abs() - half[0]).max(0.0), (v.abs() - half[1]).max(0.0));
                ex.hypot(ey) <= margin
            }
        }
    }

    /// Axis-aligned bounds grown by `margin`: (min, max) corners.
    pub fn bounds(&self, margin: f64) -> [[f64; 2]; 2] {
        let (c, r) = match self {
            Footprint::Disc { centre, radius } => (*centre, [*radius, *radius]),
            Footprint::Rect { centre, half, yaw } => {
                let (s, co) = yaw.sin_cos();
                (
                    *centre,
                    [
                        (co * half[0]).abs() + (s * half[1]).abs(),
                        (s * half[0]).abs() + (co * half[1]).abs(),
                    ],
                )
            }
        };
        [
            [c[0] - r[0] - margin, c[1] - r[1] - margin],
            [c[0] + r[0] + margin, c[1] + r[1] + margin],
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_l_shape_has_six_walls_and_its_area() {
        // 2 m x 2 m with a 1 m x 1 m corner cut out.
        let plan = Plan::of(&[Rect::new(0, 0, 40, 20), Rect::new(0, 20, 20, 20)]);
        assert!((plan.area_m2() - 3.0).abs() < 1e-9);
        assert_eq!(plan.boundary_segments().len(), 6);
        assert_eq!(plan.size_m(), [2.0, 2.0]);
    }

    #[test]
    fn an_alcove_opens_the_corridor_wall() {
        // A 4 m x 1 m corridor with a 1 m x 1 m alcove above its middle: the corridor's top
        // wall is split around the opening.
        let plan = Plan::of(&[Rect::new(0, 0, 80, 20), Rect::new(30, 20, 20, 20)]);
        let top_of_corridor = plan
            .boundary_segments()
            .iter()
            .filter(|(a, b)| {
                (a[1] - b[1]).abs() < 1e-9
                    && (a[1] - plan.corner_m(0, i64::from(20 + PAD))[1]).abs() < 1e-9
            })
            .count();
        assert_eq!(top_of_corridor, 2);
    }

    #[test]
    fn a_wall_of_obstacles_cuts_the_path() {
        let plan = Plan::of(&[Rect::new(0, 0, 60, 20)]);
        let mut occ = Occupancy::of(&plan, 0.0);
        let free: Vec<bool> = occ.blocked.iter().map(|b| !b).collect();
        let start = occ.cell_of([-1.2, 0.0]).expect("on the grid");
        let goal = occ.cell_of([1.2, 0.0]).expect("on the grid");
        assert!(occ.reachable(&free, start)[goal.1 * occ.nx + goal.0]);
        occ.mark(&Footprint::Rect {
            centre: [0.0, 0.0],
            half: [0.1, 0.6],
            yaw: 0.0,
        });
        let free: Vec<bool> = occ.blocked.iter().map(|b| !b).collect();
        assert!(!occ.reachable(&free, start)[goal.1 * occ.nx + goal.0]);
    }
}
