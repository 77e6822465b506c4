//! MagOps: the mission-control service and the command-line tool around the estimator.
//!
//! `app(state)` builds the router and `run(config, listener, shutdown)` serves it with the
//! reconstruction workers, so that tests can start the whole service on port 0.
//!
//! The layer rule (docs/architecture.md): each room uses only the rooms below it, never one
//! above, and no import circle joins two rooms.
//!
//! 1. entry points: `cli`, `startup`, `demo`, and the measuring `tools` (feature `tools`);
//! 2. `http`: routes, extractors, layers, and `http::error`, the only place that knows status
//!    codes and problem documents;
//! 3. `jobs`: the workers with their leases and the scheduler of periodic tasks;
//! 4. `app`: the use cases, one file per aggregate, each owning its transaction;
//! 5. `db` (all SQL, typed rows, `DbError`), `ingest` (uploads parsed whole or refused),
//!    `metrics`, `outbound`;
//! 6. `domain`: the rules, with no SQL and no HTTP (`RuleError`);
//! 7. `config`; leaf libraries without I/O: `radio`, `beacons`, `plots`, `exports`; and the
//!    `estimator` crate.
pub mod app;
pub mod beacons;
pub mod cli;
pub mod config;
pub mod db;
pub mod demo;
pub mod domain;
pub mod exports;
pub mod http;
pub mod ingest;
pub mod jobs;
pub mod logging;
pub mod metrics;
pub mod outbound;
pub mod plots;
pub mod radio;
pub mod startup;
#[cfg(feature = "tools")]
pub mod tools;

pub use config::Config;
pub use http::{app, AppState};
pub use startup::run;
