//! The rules of the service, with no HTTP and no SQL: roles, satellites and stations as they
//! are accepted, run states and the comparison of two runs, uplink limits, the gate a run must
//! pass and the uplink state machine, and the gain design shared by the API and the CLI.
pub mod gains;
pub mod roles;
pub mod runs;
pub mod satellites;
pub mod stations;
pub mod uplinks;
