//! The background work of an instance. Reconstruction runs, queued in the `runs` table by
//! `app::runs`, are claimed with a lease and completed by the pool of [`worker`]s; the same
//! workers do the multi-pass [`calibrations`] when no run is queued. The [`scheduler`] runs the
//! periodic tasks ([`webhooks`] delivery and checks, the closing of live passes); the TLE feed
//! is fetched by [`tle_fetch`].
pub mod calibrations;
pub mod scheduler;
pub mod setup;
pub mod tle_fetch;
pub mod webhooks;
pub mod worker;

pub use setup::WorkerSetup;
pub use worker::{expire_leases, run_next, spawn};
