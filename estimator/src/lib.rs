//! MagOps estimator: the flight-dynamics core, pure computation with no I/O.
//!
//! Frames, quaternions and units follow `CONVENTIONS.md`: quaternions are scalar-last, the
//! attitude matrix maps orbital to body axes, fields are in nT, rates in rad/s inside the code.
pub mod attitude;
pub mod calibration;
pub mod control;
pub mod ekf;
pub mod environment;
pub mod error;
pub mod geomag;
pub mod integrate;
pub mod least_squares;
pub mod montecarlo;
pub mod orbit;
pub mod passes;
pub mod pipeline;
pub mod priors;
pub mod reconstruction;
pub mod sim;
pub mod telemetry;
pub mod time;

pub use error::{Error, Result};
