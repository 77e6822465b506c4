//! The use cases, one file per aggregate: what a handler, the demo seed, the CLI and a
//! background job all call. Each checks the domain's rules, writes through `db` in one
//! `BEGIN IMMEDIATE` transaction and audits; none knows HTTP.
pub mod alarms;
pub mod error;
pub mod live;
pub mod passes;
pub mod runs;
pub mod satellites;
pub mod stations;
pub mod tles;
pub mod uplinks;
pub mod users;

pub use error::{AppError, AppResult};
