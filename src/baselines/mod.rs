//! Baselines of the paper's Table I: constant velocity (the simplest floor) and an extended
//! Kalman filter with a constant-turn-rate-and-velocity model. One mode each.

mod cv;
mod ekf;

pub use cv::ConstantVelocity;
pub use ekf::Ekf;
