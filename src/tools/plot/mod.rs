//! `roboloop plot`: PNG and SVG figures of a run's or a batch's outputs, with plotters.
//!
//! - [`inputs`]: reading `report.json`, `trace.csv`, `run.mcap` (planned paths), and
//!   `summary.json` / `runs.jsonl`; the run's scene rebuilt from its scenario and seed.
//! - [`scene`]: walls' and obstacles' footprints, a road's surface and centre line.
//! - [`map`]: trajectory over the map (binary-segnet-mobile-robot.txt Figures 13 and 15),
//!   a quadrotor's ground track over the road (edrsnet-uav-road-following.txt Figure 11).
//! - [`series`]: the steering-angle change over time (binary-segnet Figure 16), the
//!   quadrotor's distance from the centre line, the arm's peg and force over time.
//! - [`success`]: success rate per configuration with its Wilson 95 % interval
//!   (peg-in-hole-segmentation.txt Figure 17).
//! - [`canvas`]: the embedded font, colours, legends, one drawing written as PNG and SVG;
//!   [`raster`]: the PNG backend with even glyph placement.
//! - [`folder`]: which figures a folder gets.
//!
//! It reads outputs only: nothing is simulated again, and a figure shows only what the
//! outputs (and the scenario file they name) hold.

pub mod canvas;
pub mod folder;
pub mod inputs;
pub mod map;
pub mod raster;
pub mod scene;
pub mod series;
pub mod success;

pub use folder::{PlotOptions, Plotted, plot, plot_with};
