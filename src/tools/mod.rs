//! The tools around the loop: [`batch`] runs and sweeps over seeds, [`dataset`] and
//! [`learn`] make data and train segmentation models, [`bench`] measures speed,
//! [`camera_study`] measures a camera's sensitivity to rotation, [`render_frames`] saves
//! camera frames, and [`plot`] draws figures from run folders.

pub mod batch;
pub mod bench;
pub mod camera_study;
pub mod dataset;
pub mod learn;
pub mod plot;
pub mod render_frames;
