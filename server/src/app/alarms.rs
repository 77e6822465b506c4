//! Housekeeping limits and alarms: every decoded frame is checked at intake, in the
//! transaction that stores it, against its satellite's limits; a violation opens an alarm (or
//! counts on the open one), audits it and queues a `telemetry.limit` webhook event.
use crate::app::{AppError, AppResult};
use crate::db::{self, alarms::Seen, audit, Pool, Tx};
use crate::domain::alarms::AlarmLimits;
use crate::domain::RuleError;
use serde_json::{json, Value};

/// A satellite's limit set in force: its own, or the SiriusSat defaults without one; and
/// whether it is the defaults.
pub async fn limits_of(
    pool: &Pool,
    satellite_id: i64,
) -> AppResult<(AlarmLimits, Option<db::alarms::LimitsRow>)> {
    let row = db::alarms::limits(pool, satellite_id).await?;
    Ok((in_force(row.as_ref().map(|r| r.limits.as_str()))?, row))
}

/// The limits in force from a satellite's stored set (JSON), or the defaults without one.
fn in_force(stored: Option<&str>) -> AppResult<AlarmLimits> {
    match stored {
        Some(text) => serde_json::from_str(text)
            .map_err(|e| RuleError::corrupt(format!("stored alarm limits: {e}")).into()),
        None => Ok(AlarmLimits::siriussat_defaults()),
    }
}

/// Whether a name is a field the beacon decoder gives.
pub fn is_decoded_field(name: &str) -> bool {
    crate::beacons::field_names().any(|n| n == name)
}

/// Replaces a satellite's limit set (the caller checks the admin role), audited with its
/// size, in one write transaction. 404 without the satellite, 422 naming the entry at fault.
pub async fn set_limits(
    pool: &Pool,
    user: i64,
    satellite_id: i64,
    input: AlarmLimits,
) -> AppResult<AlarmLimits> {
    let mut write = db::begin_write(pool).await?;
    let tx = &mut write;
    let limits = input.validated(&is_decoded_field)?;
    if db::satellites::by_id_in(tx, satellite_id).await?.is_none() {
        return Err(RuleError::not_found(&format!("satellite {satellite_id}")).into());
    }
    let text = serde_json::to_string(&limits).map_err(AppError::internal)?;
    db::alarms::set_limits(tx, satellite_id, &text, user).await?;
    audit(
        tx,
        Some(user),
        "alarm_limits.set",
        &format!("satellite/{satellite_id}"),
        Some(&format!(
            "{} ranges, {} flags",
            limits.limits.len(),
            limits.flags.len()
        )),
    )
    .await?;
    write.commit().await?;
    Ok(limits)
}

/// One stored frame as intake checks it.
pub struct Checked<'a> {
    pub frame: i64,
    pub time_utc: Option<&'a str>,
    /// The decoded frame as stored (`{"kind", …, "fields": {…}}`).
    pub decoded: &'a Value,
}

/// Checks a pass's newly stored frames against the satellite's limits, in the transaction
/// that stores them: each violation opens an alarm (audited `alarm.open`, webhook
/// `telemetry.limit`) or counts on the open one of its field and severity. The alarms opened.
pub(super) async fn check_frames(
    tx: &mut Tx<'_>,
    satellite_id: i64,
    pass_id: i64,
    frames: &[Checked<'_>],
) -> AppResult<Vec<i64>> {
    let limits = in_force(db::alarms::limits_in(tx, satellite_id).await?.as_deref())?;
    let mut opened = Vec::new();
    for f in frames {
        let Some(fields) = f.decoded.get("fields").and_then(Value::as_object) else {
            continue;
        };
        for v in limits.check(fields) {
            let seen = Seen {
                pass_id,
                frame: f.frame,
                time_utc: f.time_utc,
                value: v.value,
            };
            let severity = v.severity.as_str();
            if let Some(id) = db::alarms::open_of(tx, satellite_id, &v.field, severity).await? {
                db::alarms::count_on(tx, id, &v.limit, &seen).await?;
                continue;
            }
            let id =
                db::alarms::open(tx, satellite_id, &v.field, severity, &v.limit, &seen).await?;
            let detail = format!(
                "{severity}: {} = {} outside {} (pass {pass_id}, frame {})",
                v.field, v.value, v.limit, f.frame
            );
            audit(
                tx,
                None,
                "alarm.open",
                &format!("alarm/{id}"),
                Some(&detail),
            )
            .await?;
            let event = json!({
                "alarm_id": id,
                "satellite_id": satellite_id,
                "pass_id": pass_id,
                "frame": f.frame,
                "time_utc": f.time_utc,
                "field": v.field,
                "value": v.value,
                "limit": v.limit,
                "severity": severity,
            });
            let object = format!("alarm/{id}");
            db::webhooks::enqueue(tx, "telemetry.limit", &object, Some(&object), &event).await?;
            opened.push(id);
        }
    }
    Ok(opened)
}

/// Acknowledges an open alarm (the caller checks the operator role), audited: 404 without it,
/// 409 when it was acknowledged already (naming by whom).
pub async fn acknowledge(pool: &Pool, user: i64, id: i64) -> AppResult<()> {
    let mut tx = db::begin_write(pool).await?;
    match db::alarms::state_in(&mut tx, id).await? {
        None => return Err(RuleError::not_found(&format!("alarm {id}")).into()),
        Some((state, by)) if state != "open" => {
            return Err(RuleError::conflict(format!(
                "alarm {id} is acknowledged already{}",
                by.map(|b| format!(" (by {b})")).unwrap_or_default()
            ))
            .into())
        }
        Some(_) => {}
    }
    db::alarms::acknowledge(&mut tx, id, user).await?;
    audit(
        &mut tx,
        Some(user),
        "alarm.ack",
        &format!("alarm/{id}"),
        None,
    )
    .await?;
    tx.commit().await?;
    Ok(())
}
