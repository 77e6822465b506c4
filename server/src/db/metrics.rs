//! The mission's state as `/metrics` reads it at scrape time: one aggregate query per metric,
//! the same SQL on SQLite and PostgreSQL. Labels are satellite and station names, uplink and
//! outbox states and frame kinds: sets an operator keeps small, never ids a client invents.
use super::{DbResult, Pool};

/// What one scrape reads from the database.
#[derive(Debug, Default, Clone)]
pub struct MissionStats {
    /// Per satellite: the epoch of its newest TLE/OMM (RFC 3339).
    pub newest_epoch: Vec<(String, String)>,
    /// Uplinks by state (every state, 0 included).
    pub uplinks: Vec<(String, i64)>,
    /// Webhook outbox events by state: `pending`, `delivered`, `gave_up` (0 included).
    pub outbox: Vec<(String, i64)>,
    /// Frames by station name (`(none)` without one) and kind.
    pub frames: Vec<(String, String, i64)>,
    /// SiDS passes still open (frames may still join them).
    pub live_passes: i64,
    /// Per satellite: when its newest succeeded run finished (RFC 3339).
    pub last_success: Vec<(String, String)>,
    /// Open (unacknowledged) housekeeping alarms by severity, 0 included.
    pub alarms_open: Vec<(String, i64)>,
}

/// The uplink states, so that a state with no uplink is a 0 rather than a missing series.
const UPLINK_STATES: [&str; 4] = ["draft", "approved", "sent", "cancelled"];
const OUTBOX_STATES: [&str; 3] = ["pending", "delivered", "gave_up"];

fn with_zeros(states: &[&str], rows: Vec<(String, i64)>) -> Vec<(String, i64)> {
    let mut out: Vec<(String, i64)> = states.iter().map(|s| (s.to_string(), 0)).collect();
    for (state, n) in rows {
        match out.iter_mut().find(|(s, _)| *s == state) {
            Some(slot) => slot.1 += n,
            None => out.push((state, n)),
        }
    }
    out
}

/// Reads everything `/metrics` shows of the mission.
pub async fn mission_stats(pool: &Pool) -> DbResult<MissionStats> {
    // `max` of the RFC 3339 text is the newest: every time is written in one UTC format.
    let newest_epoch = sqlx::query_as(
        "SELECT s.name, max(t.epoch_utc) FROM tles t JOIN satellites s ON s.id = t.satellite_id \
         GROUP BY s.name ORDER BY s.name",
    )
    .fetch_all(pool)
    .await?;
    let uplinks = sqlx::query_as("SELECT state, count(*) FROM uplinks GROUP BY state")
        .fetch_all(pool)
        .await?;
    let outbox = sqlx::query_as(
        "SELECT CASE WHEN delivered_at IS NOT NULL THEN 'delivered' \
         WHEN gave_up_at IS NOT NULL THEN 'gave_up' ELSE 'pending' END, count(*) \
         FROM webhook_events GROUP BY 1",
    )
    .fetch_all(pool)
    .await?;
    // A file upload's frames count for its pass's station; a SiDS frame counts once for each
    // station that reported it (its receptions), which is what a station owner looks for.
    let frames: Vec<(String, String, i64)> = sqlx::query_as(
        "SELECT coalesce(s.name, '(none)'), f.kind, count(*) FROM frames f \
         JOIN passes p ON p.id = f.pass_id LEFT JOIN stations s ON s.id = p.station_id \
         WHERE p.format <> 'sids' GROUP BY 1, 2 \
         UNION ALL \
         SELECT coalesce(s.name, '(none)'), f.kind, count(*) FROM sids_receptions r \
         JOIN frames f ON f.pass_id = r.pass_id AND f.idx = r.frame_idx \
         LEFT JOIN stations s ON s.id = r.station_id GROUP BY 1, 2",
    )
    .fetch_all(pool)
    .await?;
    let mut merged: Vec<(String, String, i64)> = Vec::new();
    for (station, kind, n) in frames {
        match merged
            .iter_mut()
            .find(|(s, k, _)| *s == station && *k == kind)
        {
            Some(slot) => slot.2 += n,
            None => merged.push((station, kind, n)),
        }
    }
    let live_passes =
        sqlx::query_scalar("SELECT count(*) FROM passes WHERE live_until IS NOT NULL")
            .fetch_one(pool)
            .await?;
    let last_success = sqlx::query_as(
        "SELECT s.name, max(r.finished_at) FROM runs r JOIN passes p ON p.id = r.pass_id \
         JOIN satellites s ON s.id = p.satellite_id \
         WHERE r.status = 'succeeded' AND r.finished_at IS NOT NULL \
         GROUP BY s.name ORDER BY s.name",
    )
    .fetch_all(pool)
    .await?;
    Ok(MissionStats {
        newest_epoch,
        uplinks: with_zeros(&UPLINK_STATES, uplinks),
        outbox: with_zeros(&OUTBOX_STATES, outbox),
        frames: merged,
        live_passes,
        last_success,
        alarms_open: super::alarms::open_counts(pool).await?,
    })
}
