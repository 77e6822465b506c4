//! The documents of the API that carry a type of another room: a rule or use-case type of
//! `app/` or `domain/`, a row of `db/`, a report of `ingest.rs` or `jobs/`, a package of
//! `radio/`, a plot of `plots/`. Each has its serde attributes (the wire format) and its OpenAPI
//! schema (utoipa), converted with `From` to and from the type it stands for, so that only
//! `http/` knows HTTP and OpenAPI. Each keeps its type's name: the schema's name, and the name
//! serde's messages give. The conversions of rows and reports destructure them whole, so that a
//! member added to one fails to compile here until its document has it too (or names it as
//! left out).
mod alarms;
mod audit;
mod passes;
mod plots;
mod satellites;
mod tles;
mod uplinks;
mod users;
mod webhooks;

pub use alarms::{AlarmLimits, AlarmRow, Flag, Limit, Severity};
pub use audit::AuditRow;
pub use passes::{ClockOffset, FrameReport, ReceptionRow, RunStatus, SidsForm, Taken};
pub use plots::PlotName;
pub use satellites::{Gains, Limits, SatelliteIn, StationIn, StationRow};
pub use tles::{FetchReport, SatelliteFetch, TleRow, TleSourceRow};
pub use uplinks::{DownloadFormat, Fields, UplinkIn, UplinkState};
pub use users::{Permissions, Role, TokenRow, User, UserRow};
pub use webhooks::WebhookRow;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::domain::{alarms, roles, runs, satellites, stations, uplinks};
    use crate::{db, ingest, jobs::tle_fetch, plots, radio::package};
    use serde::Serialize;
    use serde_json::json;

    /// A row or report and its document write the same JSON.
    fn mirrors<T: Serialize, D: Serialize + From<T>>(row: T) {
        let want = serde_json::to_value(&row).unwrap();
        assert_eq!(serde_json::to_value(D::from(row)).unwrap(), want);
    }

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
            "AlarmRow",
            "AuditRow",
            "FrameReport",
            "ReceptionRow",
            "PlotName",
            "StationRow",
            "TleRow",
            "TleSourceRow",
            "SatelliteFetch",
            "FetchReport",
            "Fields",
            "TokenRow",
            "WebhookRow",
        ] {
            assert!(schemas.contains_key(name), "{name} not in the components");
        }
    }

    /// The documents read and write what their rule types do: same members, same defaults; those
    /// of rows and reports write what their types do (the skipped members left out, `omm` as an
    /// object, the cursor kept).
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
        let t = || "2024-05-01T12:00:00Z".to_string();
        mirrors::<_, AlarmRow>(db::alarms::AlarmRow {
            id: 1,
            satellite_id: 2,
            satellite: "s".into(),
            field: "battery_voltage_mV".into(),
            severity: "critical".into(),
            state: "open".into(),
            limit: "7000 ≤ battery_voltage_mV ≤ 8400".into(),
            violations: 3,
            first_pass_id: 4,
            first_frame: 5,
            first_utc: Some(t()),
            first_value: 6900.0,
            last_pass_id: 7,
            last_frame: 8,
            last_utc: None,
            last_value: 6800.0,
            opened_at: t(),
            acked_at: None,
            acked_by: Some("op".into()),
        });
        mirrors::<_, AuditRow>(db::audit::AuditRow {
            id: 1,
            at: t(),
            user: None,
            action: "uplink.approve".into(),
            object: "uplink/3".into(),
            detail: Some("d".into()),
        });
        let frame = |error: Option<String>| ingest::FrameReport {
            index: 2,
            kind: "error".into(),
            error,
            received_utc: Some(t()),
            onboard_utc: None,
            decoded: Some(json!({"a": 1})),
            raw: vec![1, 2, 3],
        };
        mirrors::<_, FrameReport>(frame(Some("bad".into())));
        mirrors::<_, FrameReport>(frame(None));
        let text = serde_json::to_value(FrameReport::from(frame(None))).unwrap();
        assert_eq!(
            text,
            json!({"index": 2, "kind": "error", "received_utc": t()})
        );
        let reception = db::passes::ReceptionRow {
            key: 9,
            frame: 8,
            station_id: Some(1),
            station: Some("st".into()),
            source: None,
            received_utc: Some(t()),
            latitude: Some(1.5),
            longitude: None,
            reported_at: None,
        };
        mirrors::<_, ReceptionRow>(reception.clone());
        assert_eq!(ReceptionRow::from(reception).key, 9, "the cursor");
        for p in plots::PlotName::ALL {
            mirrors::<_, PlotName>(p);
            assert_eq!(
                serde_json::to_value(PlotName::from(p)).unwrap(),
                json!(p.as_str())
            );
        }
        mirrors::<_, StationRow>(db::stations::StationRow {
            id: 1,
            name: "x".into(),
            lat_deg: 1.0,
            lon_deg: 2.0,
            alt_m: 3.0,
            min_elevation_deg: 4.0,
            callsign: Some("MAGOPS".into()),
        });
        let tle = |omm: Option<&str>| db::tles::TleRow {
            id: 1,
            name: Some("S".into()),
            line1: None,
            line2: None,
            epoch_utc: t(),
            omm: omm.map(Into::into),
        };
        mirrors::<_, TleRow>(tle(None));
        mirrors::<_, TleRow>(tle(Some(r#"{"NORAD_CAT_ID":123456,"MEAN_MOTION":15.5}"#)));
        let text = serde_json::to_value(TleRow::from(tle(Some(r#"{"NORAD_CAT_ID":1}"#)))).unwrap();
        assert_eq!(
            text["omm"],
            json!({"NORAD_CAT_ID": 1}),
            "an object, not a string"
        );
        mirrors::<_, TleSourceRow>(db::tles::TleSourceRow {
            url: "https://x/{norad}".into(),
            set_by: Some("admin".into()),
            set_at: t(),
            next_fetch_at: None,
            last_fetch_at: Some(t()),
        });
        let fetch = |error: Option<String>| tle_fetch::SatelliteFetch {
            satellite_id: 1,
            norad_id: 2,
            stored: vec![t()],
            already_stored: 3,
            error,
        };
        mirrors::<_, SatelliteFetch>(fetch(None));
        mirrors::<_, FetchReport>(tle_fetch::FetchReport {
            source: "https://x".into(),
            fetched_at: t(),
            stored: 1,
            failures: 1,
            satellites: vec![fetch(None), fetch(Some("timed out".into()))],
        });
        mirrors::<_, Fields>(package::Fields {
            version: 1,
            norad_id: 57_172,
            sequence: 4,
            created_unix_s: 1_700_000_000,
            valid_from_unix_s: 1_700_000_000,
            valid_until_unix_s: 1_700_086_400,
            k_omega: 0.5,
            k_a: 1.25,
            mag_bias_nt: [-12, 0, 300],
            gyro_bias_mdps: [1, -2, 3],
        });
        let token = |station_id: Option<i64>| db::users::TokenRow {
            id: 1,
            user_id: 2,
            label: Some("laptop".into()),
            created_at: t(),
            expires_at: Some(t()),
            revoked_at: None,
            station_id,
        };
        mirrors::<_, TokenRow>(token(None));
        mirrors::<_, TokenRow>(token(Some(3)));
        let webhook = |secret: Option<String>| db::webhooks::WebhookRow {
            url: "https://hooks.example/x".into(),
            set_by: Some("admin".into()),
            set_at: t(),
            events: Some(vec!["run.*".into()]),
            secret,
        };
        mirrors::<_, WebhookRow>(webhook(None));
        mirrors::<_, WebhookRow>(webhook(Some("mgw_secret".into())));
        mirrors::<_, UserRow>(db::users::UserRow {
            id: 1,
            name: "u".into(),
            role: roles::Role::Approver,
            created_at: t(),
            created_by: None,
            root: Some("root".into()),
            disabled_at: None,
        });
    }
}
