//! MagOps: the mission-control service and the command-line tool around the estimator.
pub mod bench;
pub mod cli;
