//! Grid placement and cell indexing.

use serde::{Deserialize, Serialize};

/// Errors from building grids and fusing observations.
#[derive(Debug, thiserror::Error)]
pub enum GridError {
    /// The cell size is not a positive finite number.
    #[error("grid resolution must be positive and finite, got {resolution_m} m")]
    Resolution {
        /// The rejected value, metres.
        resolution_m: f64,
    },
    /// The origin is not finite.
    #[error("grid origin must be finite, got {origin_m:?}")]
    Origin {
        /// The rejected value, metres.
        origin_m: [f64; 2],
    },
    /// Zero cells, or more than `u32::MAX - 1` of them.
    #[error("grid size {width} x {height} is empty or too large")]
    Size {
        /// Cells along x.
        width: usize,
        /// Cells along y.
        height: usize,
    },
    /// An observation or stored cell array whose length does not match the grid.
    #[error("cell array has {actual} values, the grid has {expected} cells")]
    Cells {
        /// Cells in the grid.
        expected: usize,
        /// Values given.
        actual: usize,
    },
}

/// A cell index: `ix` along world x, `iy` along world y.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Cell {
    /// Column, along world x.
    pub ix: usize,
    /// Row, along world y.
    pub iy: usize,
}

/// Placement and size of a grid in the world frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct GridGeometry {
    /// World xy of the outer corner of cell (0, 0), metres.
    pub origin_m: [f64; 2],
    /// Cell edge length, metres (the papers' 200 x 200 grids: typically 0.01-0.05).
    pub resolution_m: f64,
    /// Cells along x.
    pub width: usize,
    /// Cells along y.
    pub height: usize,
}

impl GridGeometry {
    /// A validated geometry.
    pub fn new(
        origin_m: [f64; 2],
        resolution_m: f64,
        width: usize,
        height: usize,
    ) -> Result<Self, GridError> {
        if !(resolution_m.is_finite() && resolution_m > 0.0) {
            return Err(GridError::Resolution { resolution_m });
        }
        if !(origin_m[0].is_finite() && origin_m[1].is_finite()) {
            return Err(GridError::Origin { origin_m });
        }
        let cells = width.saturating_mul(height);
        if cells == 0 || cells >= u32::MAX as usize {
            return Err(GridError::Size { width, height });
        }
        Ok(Self {
            origin_m,
            resolution_m,
            width,
            height,
        })
    }

    /// Number of cells.
    pub fn len(&self) -> usize {
        self.width * self.height
    }

    /// Always false for a validated geometry (kept for clippy's `len_without_is_empty`).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Row-major index of a cell (the caller keeps `cell` inside the grid).
    pub fn index(&self, cell: Cell) -> usize {
        cell.iy * self.width + cell.ix
    }

    /// The cell at a row-major index.
    pub fn cell(&self, index: usize) -> Cell {
        Cell {
            ix: index % self.width,
            iy: index / self.width,
        }
    }

    /// Whether a cell lies inside the grid.
    pub fn contains(&self, cell: Cell) -> bool {
        cell.ix < self.width && cell.iy < self.height
    }

    /// The cell containing a world point, or `None` outside the grid (or non-finite input).
    pub fn world_to_cell(&self, point_m: [f64; 2]) -> Option<Cell> {
        let fx = (point_m[0] - self.origin_m[0]) / self.resolution_m;
        let fy = (point_m[1] - self.origin_m[1]) / self.resolution_m;
        // NaN fails both comparisons, so it lands in `None` too.
        let inside = fx >= 0.0 && fy >= 0.0 && fx < self.width as f64 && fy < self.height as f64;
        inside.then_some(Cell {
            ix: fx as usize,
            iy: fy as usize,
        })
    }

    /// World xy of a cell's centre, metres.
    pub fn cell_to_world(&self, cell: Cell) -> [f64; 2] {
        [
            self.origin_m[0] + (cell.ix as f64 + 0.5) * self.resolution_m,
            self.origin_m[1] + (cell.iy as f64 + 0.5) * self.resolution_m,
        ]
    }
}
