//! The API end to end through real HTTP, in one test binary (one link, one build of the
//! helpers): the service in-process through `magops::run` on port 0 with the queue driven by
//! the test, or a real `magops serve` process where the process matters (SIGKILL and resume,
//! SIGTERM, the demo seed).
mod alarms;
mod clock;
mod common;
mod exports;
mod golden;
mod ingest_edges;
mod lists;
mod live;
mod live_day;
mod mission;
mod multi;
mod omm_pg;
mod ops;
mod problems;
mod regress;
mod roles;
mod schedule;
mod security;
mod security_runs;
mod service;
mod service_process;
mod sids_dedupe;
mod uplink;
