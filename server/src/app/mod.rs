//! The use cases, one file per aggregate: what a handler, the demo seed, the CLI and a
//! background job all call. Each takes the pool and owns its write transaction: it begins it
//! (`db::begin_write`: `BEGIN IMMEDIATE` on SQLite), checks the domain's rules, writes through
//! `db`, audits and commits. Steps that take the caller's `Tx` stay inside `app/`, composed
//! into one function per use case. None knows HTTP.
pub mod alarms;
pub mod calibrations;
pub mod error;
pub mod live;
pub mod passes;
pub mod runs;
pub mod satellites;
pub mod stations;
pub mod tles;
pub mod uplinks;
pub mod users;
pub mod webhooks;

pub use error::{AppError, AppResult};
