//! Run results in the formats other tools read: the series as CSV and the reconstructed
//! attitude as a CCSDS Attitude Ephemeris Message. Pure code: values in, text out.
pub mod aem;
pub mod series;
