//! Bytes on the air, with no knowledge of the database or HTTP: AX.25 addresses and frames,
//! KISS, the upload containers (hex lines, KISS streams, SatNOGS files), and the MagOps command
//! package that goes up, and the KISS-over-TCP link to a TNC that sends it.
pub mod ax25;
pub mod containers;
pub mod kiss;
pub mod package;
pub mod tnc;

pub use ax25::Callsign;
