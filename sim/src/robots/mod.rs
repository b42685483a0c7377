//! Robot models: bodies, joints, actuators and the sensors that read them.

pub mod diff_drive;
pub mod panda;
pub mod quadrotor;
