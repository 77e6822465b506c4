//! MagOps: the mission-control service and the command-line tool around the estimator.
//!
//! `app(state)` builds the router and `run(config, listener, shutdown)` serves it with the
//! reconstruction workers, so that tests can start the whole service on port 0.
//!
//! Layers, each using only those below it: `radio`, `beacons`, `plots` (bytes and pictures,
//! no I/O) · `config`, `error` · `domain` (rules, no SQL, no HTTP) · `db` (queries) · `ingest`,
//! `jobs`, `service` (write paths) · `http` (routes) · `startup`, `demo`, `cli`.
pub mod app;
pub mod beacons;
pub mod bench;
pub mod bench_queue;
pub mod cli;
pub mod config;
pub mod db;
pub mod demo;
pub mod domain;
pub mod exports;
pub mod http;
pub mod ingest;
pub mod jobs;
pub mod load;
pub mod manage;
pub mod metrics;
pub mod outbound;
pub mod plots;
pub mod radio;
pub mod service;
pub mod sids;
pub mod startup;
pub mod telemetry;
pub mod webhooks;

pub use config::Config;
pub use http::{app, AppState};
pub use startup::run;
