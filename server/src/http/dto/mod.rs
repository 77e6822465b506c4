//! The documents of the API that carry a rule or use-case type of `app/` or `domain/` (or a
//! row of `db/` holding one): each with its serde attributes (the wire format) and its OpenAPI
//! schema (utoipa), converted with `From` to and from the type it stands for, so that only
//! `http/` knows HTTP and OpenAPI. Each keeps its type's name: the schema's name, and the name
//! serde's messages give.
mod alarms;
mod passes;
mod satellites;
mod uplinks;
mod users;

pub use alarms::{AlarmLimits, Flag, Limit, Severity};
pub use passes::{ClockOffset, RunStatus, SidsForm, Taken};
pub use satellites::{Gains, Limits, SatelliteIn, StationIn};
pub use uplinks::{DownloadFormat, UplinkIn, UplinkState};
pub use users::{Permissions, Role, User, UserRow};

#[cfg(test)]
mod tests {
    use super::*;
    use crate::domain::{alarms, roles, runs, satellites, stations, uplinks};
    use serde_json::json;

    /// Every document here is a component of the served OpenAPI document under its type's
    /// name (the names clients generate code from).
    #[test]
    fn every_document_is_a_component() {
        let (_, mut doc) = crate::http::api(1024).split_for_parts();
        crate::http::patch_bodies(&mut doc);
        crate::http::tags_and_problems(&mut doc);
        let schemas = &doc.components.as_ref().unwrap().schemas;
        for name in [
            "Role",
            "Permissions",
            "User",
            "UserRow",
            "SatelliteIn",
            "Gains",
            "Limits",
            "StationIn",
            "ClockOffset",
            "RunStatus",
            "SidsForm",
            "Taken",
            "UplinkIn",
            "UplinkState",
            "DownloadFormat",
            "Severity",
            "Limit",
            "Flag",
            "AlarmLimits",
        ] {
            assert!(schemas.contains_key(name), "{name} not in the components");
        }
    }

    /// The documents read and write what their rule types do: same members, same defaults.
    #[test]
    fn documents_keep_the_wire_format() {
        let limits = json!({"max_k_a": 5.0});
        let doc: Limits = serde_json::from_value(limits.clone()).unwrap();
        let rule: uplinks::Limits = serde_json::from_value(limits).unwrap();
        assert_eq!(
            serde_json::to_value(&doc).unwrap(),
            serde_json::to_value(&rule).unwrap()
        );
        assert_eq!(
            serde_json::to_value(Limits::from(uplinks::Limits::default())).unwrap(),
            serde_json::to_value(uplinks::Limits::default()).unwrap()
        );
        let set = alarms::AlarmLimits::siriussat_defaults();
        let text = serde_json::to_value(&set).unwrap();
        let doc: AlarmLimits = serde_json::from_value(text.clone()).unwrap();
        assert_eq!(serde_json::to_value(&doc).unwrap(), text);
        assert_eq!(alarms::AlarmLimits::from(doc), set);
        for r in roles::Role::ALL {
            assert_eq!(
                serde_json::to_value(Role::from(r)).unwrap(),
                serde_json::to_value(r).unwrap()
            );
            assert_eq!(roles::Role::from(Role::from(r)), r);
        }
        for f in uplinks::DownloadFormat::ALL {
            assert_eq!(
                serde_json::to_value(DownloadFormat::from(f)).unwrap(),
                json!(f.as_str())
            );
        }
        for s in [
            runs::RunStatus::Queued,
            runs::RunStatus::Running,
            runs::RunStatus::Succeeded,
            runs::RunStatus::Failed,
        ] {
            assert_eq!(
                serde_json::to_value(RunStatus::from(s)).unwrap(),
                json!(s.as_str())
            );
        }
        for s in [
            uplinks::UplinkState::Draft,
            uplinks::UplinkState::Approved,
            uplinks::UplinkState::Sent,
            uplinks::UplinkState::Cancelled,
        ] {
            assert_eq!(
                serde_json::to_value(UplinkState::from(s)).unwrap(),
                json!(s.as_str())
            );
        }
        let station = json!({"name": "x", "lat_deg": 1.0, "lon_deg": 2.0});
        let doc: StationIn = serde_json::from_value(station.clone()).unwrap();
        let rule: stations::StationIn = serde_json::from_value(station).unwrap();
        assert_eq!(
            serde_json::to_value(stations::StationIn::from(doc)).unwrap(),
            serde_json::to_value(rule).unwrap()
        );
        let sat = json!({"name": "s", "inertia_kgm2": [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], "dipole_max_Am2": 0.1, "gains": {"k_omega": 1.0, "k_a": 2.0}, "limits": {}});
        let doc: SatelliteIn = serde_json::from_value(sat.clone()).unwrap();
        let rule: satellites::SatelliteIn = serde_json::from_value(sat).unwrap();
        assert_eq!(
            serde_json::to_value(satellites::SatelliteIn::from(doc)).unwrap(),
            serde_json::to_value(rule).unwrap()
        );
    }
}
