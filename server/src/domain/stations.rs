//! Ground stations as the API accepts them.
use crate::domain::{RuleError, RuleResult};

/// A station token's label, listed on the dashboard and in exports as written: printable.
pub fn check_token_label(label: Option<&str>) -> RuleResult<()> {
    if label.is_some_and(|l| l.chars().any(char::is_control)) {
        return Err(
            RuleError::invalid("`label` must be printable (no control characters)").field("label"),
        );
    }
    Ok(())
}
use serde::{Deserialize, Serialize};

#[derive(Deserialize, Serialize, Clone)]
#[serde(deny_unknown_fields)]
pub struct StationIn {
    /// Not blank; no control characters.
    pub name: String,
    pub lat_deg: f64,
    pub lon_deg: f64,
    #[serde(default)]
    pub alt_m: f64,
    #[serde(default)]
    pub min_elevation_deg: f64,
    /// AX.25 callsign the station sends uplinks from (1–6 letters or digits, optional -SSID).
    #[serde(default)]
    pub callsign: Option<String>,
}

impl StationIn {
    /// Checks the ranges and the callsign; returns the station with its name trimmed and its
    /// callsign normalised.
    pub fn validated(mut self) -> RuleResult<Self> {
        for (field, v, lo, hi) in [
            ("lat_deg", self.lat_deg, -90.0, 90.0),
            ("lon_deg", self.lon_deg, -180.0, 360.0),
            ("alt_m", self.alt_m, -500.0, 10_000.0),
            ("min_elevation_deg", self.min_elevation_deg, -5.0, 90.0),
        ] {
            if !(v.is_finite() && (lo..=hi).contains(&v)) {
                return Err(
                    RuleError::invalid(format!("`{field}` {v} is outside {lo}..{hi}")).field(field),
                );
            }
        }
        // Trimmed, not blank, no control characters (one rule with satellites' names).
        self.name = super::satellites::name_field("name", &self.name)?;
        self.callsign = super::callsign_field(self.callsign.take())?;
        Ok(self)
    }
}
