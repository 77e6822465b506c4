//! Housekeeping limits and alarms.
use crate::db;
use crate::domain::alarms;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// How bad a violation is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Severity {
    Warning,
    Critical,
}

impl From<alarms::Severity> for Severity {
    fn from(s: alarms::Severity) -> Self {
        match s {
            alarms::Severity::Warning => Severity::Warning,
            alarms::Severity::Critical => Severity::Critical,
        }
    }
}

impl From<Severity> for alarms::Severity {
    fn from(s: Severity) -> Self {
        match s {
            Severity::Warning => alarms::Severity::Warning,
            Severity::Critical => alarms::Severity::Critical,
        }
    }
}

/// A range a numeric field must stay in (`min ≤ value ≤ max`; either bound may be left out).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Limit {
    /// A decoded beacon field (`docs/siriussat-beacons.md`), e.g. `battery_voltage_mV`.
    pub field: String,
    /// Lowest value within limits, in the field's unit.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min: Option<f64>,
    /// Highest value within limits, in the field's unit.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max: Option<f64>,
    pub severity: Severity,
}

impl From<alarms::Limit> for Limit {
    fn from(l: alarms::Limit) -> Self {
        Self {
            field: l.field,
            min: l.min,
            max: l.max,
            severity: l.severity.into(),
        }
    }
}

impl From<Limit> for alarms::Limit {
    fn from(l: Limit) -> Self {
        Self {
            field: l.field,
            min: l.min,
            max: l.max,
            severity: l.severity.into(),
        }
    }
}

/// A flag field that alarms when it is set (non-zero), e.g. `uab_crit`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Flag {
    pub field: String,
    pub severity: Severity,
}

impl From<alarms::Flag> for Flag {
    fn from(f: alarms::Flag) -> Self {
        Self {
            field: f.field,
            severity: f.severity.into(),
        }
    }
}

impl From<Flag> for alarms::Flag {
    fn from(f: Flag) -> Self {
        Self {
            field: f.field,
            severity: f.severity.into(),
        }
    }
}

/// A satellite's limit set (`PUT /api/v1/satellites/{id}/alarm-limits` replaces it whole).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct AlarmLimits {
    #[serde(default)]
    pub limits: Vec<Limit>,
    #[serde(default)]
    pub flags: Vec<Flag>,
}

impl From<AlarmLimits> for alarms::AlarmLimits {
    fn from(a: AlarmLimits) -> Self {
        Self {
            limits: a.limits.into_iter().map(Into::into).collect(),
            flags: a.flags.into_iter().map(Into::into).collect(),
        }
    }
}

/// An alarm, with its satellite's name and who acknowledged it.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct AlarmRow {
    pub id: i64,
    pub satellite_id: i64,
    pub satellite: String,
    /// The decoded beacon field.
    pub field: String,
    /// `warning` or `critical`.
    pub severity: String,
    /// `open` or `acknowledged`.
    pub state: String,
    /// The limit broken, e.g. `7000 ≤ battery_voltage_mV ≤ 8400` or `uab_crit set`.
    pub limit: String,
    /// Frames that broke it while the alarm was open.
    pub violations: i64,
    pub first_pass_id: i64,
    pub first_frame: i64,
    /// The first violating frame's time (reception, else corrected on-board), when known.
    pub first_utc: Option<String>,
    pub first_value: f64,
    pub last_pass_id: i64,
    pub last_frame: i64,
    pub last_utc: Option<String>,
    pub last_value: f64,
    pub opened_at: String,
    pub acked_at: Option<String>,
    pub acked_by: Option<String>,
}

impl From<db::alarms::AlarmRow> for AlarmRow {
    fn from(a: db::alarms::AlarmRow) -> Self {
        let db::alarms::AlarmRow {
            id,
            satellite_id,
            satellite,
            field,
            severity,
            state,
            limit,
            violations,
            first_pass_id,
            first_frame,
            first_utc,
            first_value,
            last_pass_id,
            last_frame,
            last_utc,
            last_value,
            opened_at,
            acked_at,
            acked_by,
        } = a;
        Self {
            id,
            satellite_id,
            satellite,
            field,
            severity,
            state,
            limit,
            violations,
            first_pass_id,
            first_frame,
            first_utc,
            first_value,
            last_pass_id,
            last_frame,
            last_utc,
            last_value,
            opened_at,
            acked_at,
            acked_by,
        }
    }
}
