//! Uplinks: the draft request, the state, the download formats.
use crate::domain::uplinks;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// A draft request.
#[derive(Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct UplinkIn {
    pub run_id: i64,
    /// Gains to send; both absent: the gain design's proposal. At most the satellite's
    /// `limits.max_k_omega` / `max_k_a`.
    #[serde(default)]
    #[schema(minimum = 0.0)]
    pub k_omega: Option<f64>,
    #[serde(default)]
    #[schema(minimum = 0.0)]
    pub k_a: Option<f64>,
    /// Validity window from now [h] (default 24).
    #[serde(default)]
    #[schema(exclusive_minimum = 0.0, maximum = 720.0)]
    pub valid_hours: Option<f64>,
    /// The station whose callsign sends it (default: the first with a callsign).
    #[serde(default)]
    pub station_id: Option<i64>,
    /// A succeeded multi-pass calibration of this satellite (docs/calibrations.md) whose pooled
    /// bias the package carries instead of the run's (`source = "multi_pass"`); the run still
    /// gives the gyro bias (or keeps the one on board) and the gain design's inputs.
    #[serde(default)]
    #[schema(minimum = 1)]
    pub calibration_id: Option<i64>,
}

impl From<UplinkIn> for crate::app::uplinks::UplinkIn {
    fn from(u: UplinkIn) -> Self {
        Self {
            run_id: u.run_id,
            k_omega: u.k_omega,
            k_a: u.k_a,
            valid_hours: u.valid_hours,
            station_id: u.station_id,
            calibration_id: u.calibration_id,
        }
    }
}

/// Where an uplink is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum UplinkState {
    Draft,
    Approved,
    Sent,
    Cancelled,
}

impl From<uplinks::UplinkState> for UplinkState {
    fn from(s: uplinks::UplinkState) -> Self {
        match s {
            uplinks::UplinkState::Draft => UplinkState::Draft,
            uplinks::UplinkState::Approved => UplinkState::Approved,
            uplinks::UplinkState::Sent => UplinkState::Sent,
            uplinks::UplinkState::Cancelled => UplinkState::Cancelled,
        }
    }
}

/// The bytes a download gives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum DownloadFormat {
    /// The package.
    Raw,
    /// The AX.25 frame with FCS.
    Ax25,
    /// The KISS frame for a TNC (the default).
    Kiss,
    /// The package as hex text.
    Hex,
}

impl From<uplinks::DownloadFormat> for DownloadFormat {
    fn from(f: uplinks::DownloadFormat) -> Self {
        match f {
            uplinks::DownloadFormat::Raw => DownloadFormat::Raw,
            uplinks::DownloadFormat::Ax25 => DownloadFormat::Ax25,
            uplinks::DownloadFormat::Kiss => DownloadFormat::Kiss,
            uplinks::DownloadFormat::Hex => DownloadFormat::Hex,
        }
    }
}
