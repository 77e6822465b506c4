//! Satellites and ground stations as the API accepts and shows them.
use crate::db;
use crate::domain::{satellites, stations, uplinks};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// A satellite as created: the keys of `SAT.json`.
#[derive(Debug, Clone, Deserialize, Serialize, ToSchema)]
pub struct SatelliteIn {
    /// Not blank; no control characters.
    #[schema(pattern = r"\S")]
    pub name: String,
    #[serde(default)]
    pub norad_id: Option<u64>,
    /// AX.25 callsign (1–6 letters or digits, optional -SSID 0–15).
    #[serde(default)]
    #[schema(pattern = r"^\s*[A-Za-z0-9]{1,6}(-([0-9]|1[0-5]))?\s*$")]
    pub callsign: Option<String>,
    /// 3×3, symmetric positive definite [kg·m²].
    #[schema(schema_with = matrix3_schema)]
    pub inertia_kgm2: [[f64; 3]; 3],
    #[serde(rename = "dipole_max_Am2")]
    #[schema(exclusive_minimum = 0.0)]
    pub dipole_max_am2: f64,
    #[serde(default = "satellites::default_mag_noise_nt", rename = "mag_noise_nT")]
    #[schema(exclusive_minimum = 0.0)]
    pub mag_noise_nt: f64,
    #[serde(default = "satellites::default_gyro_noise_dps")]
    #[schema(exclusive_minimum = 0.0)]
    pub gyro_noise_dps: f64,
    /// The gains on board, the baseline a reviewer compares a proposal against: set by an
    /// admin or by marking a package sent (an operator may leave them only as they are).
    #[serde(default)]
    pub gains: Option<Gains>,
    /// What uplink packages must respect (σ and value bounds); defaults when absent. Admin
    /// only, like the noise figures that the run gates scale with.
    #[serde(default)]
    pub limits: Option<Limits>,
}

impl From<SatelliteIn> for satellites::SatelliteIn {
    fn from(s: SatelliteIn) -> Self {
        Self {
            name: s.name,
            norad_id: s.norad_id,
            callsign: s.callsign,
            inertia_kgm2: s.inertia_kgm2,
            dipole_max_am2: s.dipole_max_am2,
            mag_noise_nt: s.mag_noise_nt,
            gyro_noise_dps: s.gyro_noise_dps,
            gains: s.gains.map(Into::into),
            limits: s.limits.map(Into::into),
        }
    }
}

/// A 3×3 matrix as three rows of three numbers: both levels' lengths in the schema (utoipa's
/// `min_items` reaches only the outer array).
fn matrix3_schema() -> utoipa::openapi::schema::Array {
    use utoipa::openapi::schema::{ArrayBuilder, ObjectBuilder, Type};
    let row = ArrayBuilder::new()
        .items(ObjectBuilder::new().schema_type(Type::Number))
        .min_items(Some(3))
        .max_items(Some(3));
    ArrayBuilder::new()
        .items(row)
        .min_items(Some(3))
        .max_items(Some(3))
        .description(Some("3×3, symmetric positive definite [kg·m²]"))
        .build()
}

/// The control gains on board (`CONVENTIONS.md`, Control): what design comparisons take as
/// the current state.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Gains {
    /// k_ω [A·m²·s/T].
    #[schema(exclusive_minimum = 0.0)]
    pub k_omega: f64,
    /// k_a [A·m²/T].
    #[schema(exclusive_minimum = 0.0)]
    pub k_a: f64,
}

impl From<satellites::Gains> for Gains {
    fn from(g: satellites::Gains) -> Self {
        Self {
            k_omega: g.k_omega,
            k_a: g.k_a,
        }
    }
}

impl From<Gains> for satellites::Gains {
    fn from(g: Gains) -> Self {
        Self {
            k_omega: g.k_omega,
            k_a: g.k_a,
        }
    }
}

/// What an uplink must respect for a satellite (`limits` of the satellite; these defaults
/// otherwise).
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Limits {
    #[serde(
        default = "uplinks::default_max_mag_bias_sigma_nt",
        rename = "max_mag_bias_sigma_nT"
    )]
    pub max_mag_bias_sigma_nt: f64,
    #[serde(default = "uplinks::default_max_gyro_bias_sigma_dps")]
    pub max_gyro_bias_sigma_dps: f64,
    #[serde(default = "uplinks::default_max_k_omega")]
    pub max_k_omega: f64,
    #[serde(default = "uplinks::default_max_k_a")]
    pub max_k_a: f64,
    #[serde(
        default = "uplinks::default_max_mag_bias_nt",
        rename = "max_mag_bias_nT"
    )]
    pub max_mag_bias_nt: f64,
    #[serde(default = "uplinks::default_max_gyro_bias_dps")]
    pub max_gyro_bias_dps: f64,
}

impl From<uplinks::Limits> for Limits {
    fn from(l: uplinks::Limits) -> Self {
        Self {
            max_mag_bias_sigma_nt: l.max_mag_bias_sigma_nt,
            max_gyro_bias_sigma_dps: l.max_gyro_bias_sigma_dps,
            max_k_omega: l.max_k_omega,
            max_k_a: l.max_k_a,
            max_mag_bias_nt: l.max_mag_bias_nt,
            max_gyro_bias_dps: l.max_gyro_bias_dps,
        }
    }
}

impl From<Limits> for uplinks::Limits {
    fn from(l: Limits) -> Self {
        Self {
            max_mag_bias_sigma_nt: l.max_mag_bias_sigma_nt,
            max_gyro_bias_sigma_dps: l.max_gyro_bias_sigma_dps,
            max_k_omega: l.max_k_omega,
            max_k_a: l.max_k_a,
            max_mag_bias_nt: l.max_mag_bias_nt,
            max_gyro_bias_dps: l.max_gyro_bias_dps,
        }
    }
}

#[derive(Deserialize, Serialize, ToSchema, Clone)]
#[serde(deny_unknown_fields)]
pub struct StationIn {
    /// Not blank; no control characters.
    #[schema(pattern = r"\S")]
    pub name: String,
    #[schema(minimum = -90.0, maximum = 90.0)]
    pub lat_deg: f64,
    #[schema(minimum = -180.0, maximum = 360.0)]
    pub lon_deg: f64,
    #[serde(default)]
    #[schema(minimum = -500.0, maximum = 10000.0)]
    pub alt_m: f64,
    #[serde(default)]
    #[schema(minimum = -5.0, maximum = 90.0)]
    pub min_elevation_deg: f64,
    /// AX.25 callsign the station sends uplinks from (1–6 letters or digits, optional -SSID).
    #[serde(default)]
    #[schema(pattern = r"^\s*[A-Za-z0-9]{1,6}(-([0-9]|1[0-5]))?\s*$")]
    pub callsign: Option<String>,
}

impl From<StationIn> for stations::StationIn {
    fn from(s: StationIn) -> Self {
        Self {
            name: s.name,
            lat_deg: s.lat_deg,
            lon_deg: s.lon_deg,
            alt_m: s.alt_m,
            min_elevation_deg: s.min_elevation_deg,
            callsign: s.callsign,
        }
    }
}

#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct StationRow {
    pub id: i64,
    pub name: String,
    pub lat_deg: f64,
    pub lon_deg: f64,
    pub alt_m: f64,
    pub min_elevation_deg: f64,
    pub callsign: Option<String>,
}

impl From<db::stations::StationRow> for StationRow {
    fn from(s: db::stations::StationRow) -> Self {
        let db::stations::StationRow {
            id,
            name,
            lat_deg,
            lon_deg,
            alt_m,
            min_elevation_deg,
            callsign,
        } = s;
        Self {
            id,
            name,
            lat_deg,
            lon_deg,
            alt_m,
            min_elevation_deg,
            callsign,
        }
    }
}
