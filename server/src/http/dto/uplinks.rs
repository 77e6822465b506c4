//! Uplinks: the draft request, the state, the download formats, a package's fields.
use crate::domain::uplinks;
use crate::radio::package;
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

/// What a package carries, in physical units.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct Fields {
    pub version: u8,
    pub norad_id: u32,
    /// Per-satellite sequence number.
    pub sequence: u32,
    /// Unix seconds.
    pub created_unix_s: u32,
    pub valid_from_unix_s: u32,
    pub valid_until_unix_s: u32,
    /// `k_ω` [A·m²·s/T] (float32).
    pub k_omega: f32,
    /// `k_a` [A·m²/T] (float32).
    pub k_a: f32,
    /// Magnetometer bias to subtract [nT], 1 nT steps.
    #[serde(rename = "mag_bias_nT")]
    pub mag_bias_nt: [i16; 3],
    /// Gyro bias to subtract [deg/s], stored in 0.001 deg/s steps.
    pub gyro_bias_mdps: [i16; 3],
}

impl From<package::Fields> for Fields {
    fn from(f: package::Fields) -> Self {
        let package::Fields {
            version,
            norad_id,
            sequence,
            created_unix_s,
            valid_from_unix_s,
            valid_until_unix_s,
            k_omega,
            k_a,
            mag_bias_nt,
            gyro_bias_mdps,
        } = f;
        Self {
            version,
            norad_id,
            sequence,
            created_unix_s,
            valid_from_unix_s,
            valid_until_unix_s,
            k_omega,
            k_a,
            mag_bias_nt,
            gyro_bias_mdps,
        }
    }
}
