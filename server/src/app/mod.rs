//! The use cases: what a handler, the demo seed, the CLI and a background job all call.
pub mod error;

pub use error::{AppError, AppResult};
