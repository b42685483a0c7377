//! What a run writes: [`report`] (`report.json`, atomic writes), [`trace`]
//! (`trace.csv`, the determinism digest), [`record`] (MCAP for Foxglove), [`ros2`]
//! (MCAP for ROS 2 tools) and [`live`] (the live view over Foxglove's WebSocket protocol).

pub mod live;
pub mod record;
pub mod report;
pub mod ros2;
pub mod trace;
