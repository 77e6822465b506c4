//! Reconstruction runs: a durable queue in the `runs` table ([`queue`]) and the pool of workers
//! that claim and complete them ([`worker`]); the same workers do the multi-pass calibrations
//! ([`calibrations`]) when no run is queued. The TLE feed is fetched periodically by
//! [`tle_fetch`].
pub mod calibrations;
pub mod queue;
pub mod tle_fetch;
pub mod worker;

pub use queue::{create_run, QueueError};
pub use worker::{expire_leases, run_next, spawn};
