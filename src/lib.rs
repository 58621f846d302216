//! ParkDiffusion: heterogeneous multi-agent, multi-modal trajectory prediction for parking lots.
//!
//! Data flows one way: files ─[`formats`]→ [`scene::Recording`] ─[`sample`]→ [`sample::Sample`]
//! → predictors ([`baselines`]) → [`eval`]. The simulator ([`sim`]) writes DLP files too.

pub mod api;
pub mod baselines;
pub mod calibrate;
pub mod data;
pub mod error;
pub mod eval;
pub mod formats;
pub mod lot;
pub mod model;
pub mod model_report;
pub mod plain_json;
pub mod predict;
pub mod progress;
pub mod sample;
pub mod scene;
pub mod seeded;
pub mod sim;
pub mod train;

pub use error::{Error, Result};
