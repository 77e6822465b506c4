//! Housekeeping limits and the alarms they raise, as Yamcs and COSMOS operators know them: a
//! decoded beacon field out of its range, or a flag that is set, opens an alarm that stays open
//! until an operator acknowledges it; more violations of the same field and severity only
//! count on the open alarm.
use crate::domain::{RuleError, RuleResult};
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

/// How bad a violation is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Severity {
    Warning,
    Critical,
}

impl Severity {
    pub fn as_str(self) -> &'static str {
        match self {
            Severity::Warning => "warning",
            Severity::Critical => "critical",
        }
    }

    pub fn parse(text: &str) -> Option<Self> {
        match text {
            "warning" => Some(Severity::Warning),
            "critical" => Some(Severity::Critical),
            _ => None,
        }
    }
}

/// A range a numeric field must stay in (`min ≤ value ≤ max`; either bound may be left out).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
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

/// A flag field that alarms when it is set (non-zero), e.g. `uab_crit`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Flag {
    pub field: String,
    pub severity: Severity,
}

/// A satellite's limit set (`PUT /api/v1/satellites/{id}/alarm-limits` replaces it whole).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AlarmLimits {
    #[serde(default)]
    pub limits: Vec<Limit>,
    #[serde(default)]
    pub flags: Vec<Flag>,
}

/// Entries a limit set may hold (ranges and flags together): more than every decoded field
/// at both severities.
pub const MAX_ENTRIES: usize = 256;

/// One field out of its limits in one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Violation {
    pub field: String,
    pub severity: Severity,
    pub value: f64,
    /// The limit as an operator reads it: `7000 ≤ battery_voltage_mV ≤ 8400`, `uab_crit set`.
    pub limit: String,
}

impl AlarmLimits {
    /// SiriusSat's defaults (a 2-cell Li-ion battery, `docs/siriussat-beacons.md` §5: 7.96 V in
    /// the real frames). Battery voltage: warning outside 7.0–8.4 V (below its nominal
    /// discharge plateau, above a full charge), critical outside 6.6–8.5 V. Battery
    /// temperatures: warning outside 0–45 °C (Li-ion charging range), critical outside
    /// −10–60 °C. Carrier board: warning outside −20–60 °C, critical outside −40–85 °C
    /// (industrial parts). The flags `uab_crit` (critical battery voltage) critical and
    /// `uab_min` (minimal battery voltage) warning. A satellite without limits of its own has
    /// these.
    pub fn siriussat_defaults() -> Self {
        let range = |field: &str, min: f64, max: f64, severity| Limit {
            field: field.into(),
            min: Some(min),
            max: Some(max),
            severity,
        };
        let mut limits = vec![
            range("battery_voltage_mV", 7000.0, 8400.0, Severity::Warning),
            range("battery_voltage_mV", 6600.0, 8500.0, Severity::Critical),
            range("board_temp_degC", -20.0, 60.0, Severity::Warning),
            range("board_temp_degC", -40.0, 85.0, Severity::Critical),
        ];
        for i in 1..=4 {
            let field = format!("battery_temp{i}_degC");
            limits.push(range(&field, 0.0, 45.0, Severity::Warning));
            limits.push(range(&field, -10.0, 60.0, Severity::Critical));
        }
        let flags = vec![
            Flag {
                field: "uab_crit".into(),
                severity: Severity::Critical,
            },
            Flag {
                field: "uab_min".into(),
                severity: Severity::Warning,
            },
        ];
        AlarmLimits { limits, flags }
    }

    /// The set, or 422 naming the entry at fault (`limits[2].min`): fields must be among
    /// `known` (the decoder's names, so that a typo cannot silence a limit), bounds finite with
    /// `min ≤ max` and at least one given, one range per field and severity, one flag entry per
    /// field, at most [`MAX_ENTRIES`] in all.
    pub fn validated(self, known: &dyn Fn(&str) -> bool) -> RuleResult<Self> {
        let entries = self.limits.len() + self.flags.len();
        if entries > MAX_ENTRIES {
            return Err(RuleError::invalid(format!(
                "{entries} limits and flags: a satellite has at most {MAX_ENTRIES}"
            ))
            .field("limits"));
        }
        let unknown = |at: String, field: &str| {
            RuleError::invalid(format!(
                "`{at}.field`: `{}` is not a decoded beacon field (docs/siriussat-beacons.md names them, e.g. battery_voltage_mV, board_temp_degC, uab_crit)",
                field.escape_debug()
            ))
            .field(format!("{at}.field"))
        };
        for (i, l) in self.limits.iter().enumerate() {
            let at = format!("limits[{i}]");
            if !known(&l.field) {
                return Err(unknown(at, &l.field));
            }
            for (name, v) in [("min", l.min), ("max", l.max)] {
                if v.is_some_and(|v| !v.is_finite()) {
                    return Err(RuleError::invalid(format!("`{at}.{name}` must be finite"))
                        .field(format!("{at}.{name}")));
                }
            }
            match (l.min, l.max) {
                (None, None) => {
                    return Err(
                        RuleError::invalid(format!("`{at}`: give `min`, `max` or both")).field(at),
                    )
                }
                (Some(lo), Some(hi)) if lo > hi => {
                    return Err(RuleError::invalid(format!(
                        "`{at}`: `min` {lo} is above `max` {hi}"
                    ))
                    .field(format!("{at}.min")))
                }
                _ => {}
            }
            if let Some(j) = self.limits[..i]
                .iter()
                .position(|o| o.field == l.field && o.severity == l.severity)
            {
                return Err(RuleError::invalid(format!(
                    "`{at}`: `{}` has a {} range already (limits[{j}])",
                    l.field,
                    l.severity.as_str()
                ))
                .field(at));
            }
        }
        for (i, f) in self.flags.iter().enumerate() {
            let at = format!("flags[{i}]");
            if !known(&f.field) {
                return Err(unknown(at, &f.field));
            }
            if let Some(j) = self.flags[..i].iter().position(|o| o.field == f.field) {
                return Err(RuleError::invalid(format!(
                    "`{at}`: `{}` is a flag already (flags[{j}])",
                    f.field
                ))
                .field(at));
            }
        }
        Ok(self)
    }

    /// The violations in one frame's decoded fields: per field the most severe one (a value
    /// below both the warning and the critical minimum is one critical violation). A field the
    /// frame does not carry, or carries as a non-number, is not checked.
    pub fn check(&self, fields: &Map<String, Value>) -> Vec<Violation> {
        let mut out: Vec<Violation> = Vec::new();
        let mut keep = |v: Violation| match out.iter_mut().find(|o| o.field == v.field) {
            Some(o) if o.severity < v.severity => *o = v,
            Some(_) => {}
            None => out.push(v),
        };
        for l in &self.limits {
            let Some(value) = fields.get(&l.field).and_then(Value::as_f64) else {
                continue;
            };
            let below = l.min.is_some_and(|m| value < m);
            let above = l.max.is_some_and(|m| value > m);
            if below || above {
                let limit = match (l.min, l.max) {
                    (Some(lo), Some(hi)) => format!("{lo} ≤ {} ≤ {hi}", l.field),
                    (Some(lo), None) => format!("{} ≥ {lo}", l.field),
                    (None, Some(hi)) => format!("{} ≤ {hi}", l.field),
                    (None, None) => continue,
                };
                keep(Violation {
                    field: l.field.clone(),
                    severity: l.severity,
                    value,
                    limit,
                });
            }
        }
        for f in &self.flags {
            let Some(value) = fields.get(&f.field).and_then(Value::as_f64) else {
                continue;
            };
            if value != 0.0 {
                keep(Violation {
                    field: f.field.clone(),
                    severity: f.severity,
                    value,
                    limit: format!("{} set", f.field),
                });
            }
        }
        out
    }
}

/// An alarm's state: open until acknowledged.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AlarmState {
    Open,
    Acknowledged,
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn fields(v: Value) -> Map<String, Value> {
        v.as_object().unwrap().clone()
    }

    #[test]
    fn the_most_severe_violation_of_a_field_is_reported() {
        let d = AlarmLimits::siriussat_defaults();
        assert!(d
            .check(&fields(
                json!({"battery_voltage_mV": 7963, "uab_crit": 0, "battery_temp1_degC": 4})
            ))
            .is_empty());
        let v = d.check(&fields(json!({"battery_voltage_mV": 6800})));
        assert_eq!(v.len(), 1);
        assert_eq!(v[0].severity, Severity::Warning);
        assert_eq!(v[0].limit, "7000 ≤ battery_voltage_mV ≤ 8400");
        let v = d.check(&fields(json!({"battery_voltage_mV": 6500})));
        assert_eq!(
            (v.len(), v[0].severity, v[0].value),
            (1, Severity::Critical, 6500.0)
        );
        let v = d.check(&fields(
            json!({"uab_crit": 1, "uab_min": 1, "board_temp_degC": 70}),
        ));
        let got: Vec<_> = v.iter().map(|v| (v.field.as_str(), v.severity)).collect();
        assert_eq!(
            got,
            [
                ("board_temp_degC", Severity::Warning),
                ("uab_crit", Severity::Critical),
                ("uab_min", Severity::Warning)
            ]
        );
        // Not a number, or not there: not checked.
        assert!(d
            .check(&fields(json!({"battery_voltage_mV": "low"})))
            .is_empty());
    }

    #[test]
    fn a_limit_set_is_refused_naming_the_entry() {
        let known = |f: &str| ["battery_voltage_mV", "uab_crit"].contains(&f);
        let set = |v: Value| serde_json::from_value::<AlarmLimits>(v).unwrap();
        let field = |v: Value| set(v).validated(&known).unwrap_err().field.clone();
        assert_eq!(
            field(
                json!({"limits": [{"field": "battery_voltage_mv", "min": 1, "severity": "warning"}]})
            ),
            Some("limits[0].field".into())
        );
        assert_eq!(
            field(json!({"limits": [{"field": "battery_voltage_mV", "severity": "warning"}]})),
            Some("limits[0]".into())
        );
        assert_eq!(
            field(
                json!({"limits": [{"field": "battery_voltage_mV", "min": 9, "max": 1, "severity": "warning"}]})
            ),
            Some("limits[0].min".into())
        );
        assert_eq!(
            field(json!({"limits": [
                {"field": "battery_voltage_mV", "min": 1, "severity": "warning"},
                {"field": "battery_voltage_mV", "max": 9, "severity": "warning"}]})),
            Some("limits[1]".into())
        );
        assert_eq!(
            field(
                json!({"flags": [{"field": "uab_crit", "severity": "critical"}, {"field": "uab_crit", "severity": "warning"}]})
            ),
            Some("flags[1]".into())
        );
        let many: Vec<Value> = (0..=MAX_ENTRIES)
            .map(|_| json!({"field": "uab_crit", "severity": "warning"}))
            .collect();
        assert_eq!(field(json!({ "flags": many })), Some("limits".into()));
        let ok = set(
            json!({"limits": [{"field": "battery_voltage_mV", "min": 7000, "severity": "critical"}]}),
        );
        assert_eq!(ok.clone().validated(&known).unwrap(), ok);
        assert!(serde_json::from_value::<AlarmLimits>(
            json!({"limits": [{"field": "x", "severity": "bad"}]})
        )
        .is_err());
    }

    #[test]
    fn the_defaults_name_only_decoded_fields() {
        let known = |f: &str| crate::beacons::field_names().any(|n| n == f);
        AlarmLimits::siriussat_defaults()
            .validated(&known)
            .expect("the defaults are a valid set");
    }
}
