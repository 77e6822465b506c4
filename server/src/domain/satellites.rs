//! Satellites as the API accepts them, and the built-in presets.
use super::uplinks::Limits;
use crate::error::{ApiError, ApiResult};
use estimator::pipeline::Satellite;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use utoipa::ToSchema;

/// A satellite as created: the keys of `SAT.json`.
#[derive(Deserialize, Serialize, ToSchema)]
pub struct SatelliteIn {
    /// Not blank.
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
    #[serde(default = "default_mag_noise_nt", rename = "mag_noise_nT")]
    #[schema(exclusive_minimum = 0.0)]
    pub mag_noise_nt: f64,
    #[serde(default = "default_gyro_noise_dps")]
    #[schema(exclusive_minimum = 0.0)]
    pub gyro_noise_dps: f64,
    /// Current gains on board: `{"k_omega", "k_a"}`.
    #[serde(default)]
    #[schema(value_type = Object)]
    pub gains: Option<Value>,
    /// What uplink packages must respect (σ and value bounds); defaults when absent.
    #[serde(default)]
    pub limits: Option<Limits>,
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

fn default_mag_noise_nt() -> f64 {
    Satellite::siriussat1().mag_noise_nt
}
fn default_gyro_noise_dps() -> f64 {
    Satellite::siriussat1().gyro_noise_dps
}

impl SatelliteIn {
    /// The estimator's view of the satellite (what runs are told).
    pub fn params(&self) -> Satellite {
        Satellite {
            name: Some(self.name.clone()),
            norad_id: self.norad_id,
            callsign: self.callsign.clone(),
            inertia_kgm2: self.inertia_kgm2,
            dipole_max_am2: self.dipole_max_am2,
            mag_noise_nt: self.mag_noise_nt,
            gyro_noise_dps: self.gyro_noise_dps,
        }
    }

    /// Checks the satellite and returns it cleaned: name trimmed, callsign normalised.
    pub fn validated(mut self) -> ApiResult<Self> {
        self.name = self.name.trim().to_string();
        if self.name.is_empty() {
            return Err(ApiError::unprocessable("`name` is empty").field("name"));
        }
        self.callsign = super::callsign_field(self.callsign.take())?;
        self.params().validate()?;
        Ok(self)
    }
}

/// The built-in presets: SiriusSat-1 and -2 (seed inertia, air-core magnetorquers) with their
/// TLEs of 2019-10-24.
pub fn preset(name: &str) -> Option<(SatelliteIn, &'static str)> {
    let base = |n: &str, norad: u64, call: &str| {
        let sat = Satellite::siriussat1();
        SatelliteIn {
            name: n.into(),
            norad_id: Some(norad),
            callsign: Some(call.into()),
            inertia_kgm2: sat.inertia_kgm2,
            dipole_max_am2: sat.dipole_max_am2,
            mag_noise_nt: sat.mag_noise_nt,
            gyro_noise_dps: sat.gyro_noise_dps,
            gains: None,
            limits: None,
        }
    };
    match name {
        "siriussat-1" => Some((base("SIRIUSSAT-1", 43595, "RS13S"), "SIRIUSSAT-1\n1 43595U 98067PG  19297.76289908 +.00016989 +00000-0 +18100-3 0  9999\n2 43595 051.6355 057.5809 0003042 242.1498 117.9189 15.64098836067869")),
        "siriussat-2" => Some((base("SIRIUSSAT-2", 43596, "RS14S"), "SIRIUSSAT-2\n1 43596U 98067PH  19297.87054907  .00021399  00000-0  22784-3 0  9995\n2 43596  51.6366  57.5993 0003498 241.4371 118.6272 15.63934802 67876")),
        _ => None,
    }
}

/// The preset names, for error messages.
pub const PRESETS: &str = "siriussat-1, siriussat-2";
