//! A satellite's TLEs: added once each (the NORAD id must be the satellite's), deleted where
//! no run used them, fetched from the feed; and the feed's setting.
use crate::app::AppResult;
use crate::db;
use crate::db::audit;
use crate::db::{DbResult, Pool, Tx};
use crate::domain::RuleError;
use chrono::Utc;
use estimator::orbit::Tle;
use estimator::time::format_utc;
use serde_json::json;

/// 422 naming `tle` unless the TLE is for the satellite's NORAD id (any, when it has none);
/// `index` is the TLE's place in its upload (0-based), said in the detail.
pub fn check_tle_norad(norad: Option<i64>, tle: &Tle, index: usize) -> AppResult<()> {
    match norad {
        Some(n) if n as u64 != tle.norad_id() => Err(RuleError::invalid(format!(
            "TLE {} is for NORAD {}, the satellite is NORAD {n}",
            index + 1,
            tle.norad_id()
        ))
        .field("tle")
        .into()),
        _ => Ok(()),
    }
}

/// Adds a TLE to a satellite after checking its NORAD id, in the caller's transaction; its id
/// when it was new.
pub(super) async fn add_tle(
    tx: &mut Tx<'_>,
    satellite_id: i64,
    tle: &Tle,
) -> AppResult<Option<i64>> {
    let norad = db::satellites::norad_of(tx, satellite_id)
        .await?
        .ok_or_else(|| RuleError::not_found(&format!("satellite {satellite_id}")))?;
    check_tle_norad(norad, tle, 0)?;
    Ok(db::tles::insert(tx, satellite_id, tle).await?)
}

/// Deletes a TLE no run used, in one write transaction.
pub async fn delete_tle(pool: &Pool, user: i64, id: i64) -> AppResult<()> {
    let mut write = db::begin_write(pool).await?;
    let tx = &mut write;
    let (satellite, runs) = db::tles::usage(tx, id)
        .await?
        .ok_or_else(|| RuleError::not_found(&format!("TLE {id}")))?;
    if runs > 0 {
        return Err(RuleError::conflict(format!(
            "TLE {id} was used by {runs} runs: it stays, so that they can be reproduced"
        ))
        .into());
    }
    db::tles::delete(tx, id).await?;
    let detail = format!("satellite {satellite}");
    audit(
        tx,
        Some(user),
        "tle.delete",
        &format!("tle/{id}"),
        Some(&detail),
    )
    .await?;
    write.commit().await?;
    Ok(())
}

/// Sets (or, with `None`, removes) the TLE feed as `admin`, audited `tle_source.set` with
/// `detail` (the URL's scheme and host, or `removed`), in one write transaction.
pub async fn set_source(pool: &Pool, admin: i64, url: Option<&str>, detail: &str) -> AppResult<()> {
    let mut tx = db::begin_write(pool).await?;
    db::tles::set_source(&mut tx, url, admin).await?;
    audit(
        &mut tx,
        Some(admin),
        "tle_source.set",
        "tle_source",
        Some(detail),
    )
    .await?;
    tx.commit().await?;
    Ok(())
}

/// One satellite of a feed fetch: which, from where (the feed's scheme and host) and as whom
/// (`None`: the job).
pub struct Fed<'a> {
    pub satellite_id: i64,
    pub name: &'a str,
    pub norad: i64,
    pub source: &'a str,
    pub user: Option<i64>,
}

/// What a feed fetch stored for one satellite.
#[derive(Debug, Default)]
pub struct FedOutcome {
    /// Epochs stored (new ones).
    pub stored: Vec<String>,
    /// Element sets whose epoch the satellite had already.
    pub already_stored: usize,
    /// Why the fetch failed.
    pub error: Option<String>,
}

/// Stores what the feed gave for one satellite in one write transaction: each new epoch once
/// (audited `tle.fetch`), or the failure (audited `tle.fetch_failed`, the webhook event
/// `tle.fetch_failed` once per satellite and minute; `on_failure` is called then, before the
/// commit).
pub async fn store_fed(
    pool: &Pool,
    fed: &Fed<'_>,
    parsed: Result<Vec<Tle>, String>,
    on_failure: impl FnOnce(),
) -> DbResult<FedOutcome> {
    let (satellite_id, norad, source, user) = (fed.satellite_id, fed.norad, fed.source, fed.user);
    let object = format!("satellite/{satellite_id}");
    let mut out = FedOutcome::default();
    let mut tx = db::begin_write(pool).await?;
    match parsed {
        Ok(orbits) => {
            for t in &orbits {
                let epoch = format_utc(&t.epoch());
                // An epoch the satellite has (from the feed, an upload or a paste) is not
                // stored again, whatever the provider changed in its text.
                if db::tles::has_epoch(&mut tx, satellite_id, &epoch).await? {
                    out.already_stored += 1;
                    continue;
                }
                match db::tles::insert_as(&mut tx, satellite_id, t, true).await? {
                    Some(id) => {
                        let detail =
                            format!("TLE {id}, epoch {epoch}, NORAD {norad} from {source}");
                        db::audit(&mut tx, user, "tle.fetch", &object, Some(&detail)).await?;
                        out.stored.push(epoch);
                    }
                    None => out.already_stored += 1,
                }
            }
        }
        Err(why) => {
            tracing::warn!("TLE feed, satellite {satellite_id} (NORAD {norad}): {why}");
            let detail = format!("NORAD {norad} from {source}: {why}");
            db::audit(&mut tx, user, "tle.fetch_failed", &object, Some(&detail)).await?;
            let event = json!({"satellite_id": satellite_id, "satellite": fed.name, "norad_id": norad, "source": source, "error": why});
            // Once per satellite and minute: an operator pressing fetch again and again, or
            // several instances, do not flood the channel.
            let key = format!(
                "tle.fetch_failed/{satellite_id}/{}",
                Utc::now().format("%Y-%m-%dT%H:%M")
            );
            db::webhooks::enqueue(&mut tx, "tle.fetch_failed", &object, Some(&key), &event).await?;
            on_failure();
            out.error = Some(why);
        }
    }
    tx.commit().await?;
    Ok(out)
}

/// Notes that the feed was fetched at `at`, in a write transaction of its own.
pub async fn mark_fetched(pool: &Pool, at: &str) -> DbResult<()> {
    let mut tx = db::begin_write(pool).await?;
    db::tles::fetched(&mut tx, at).await?;
    tx.commit().await?;
    Ok(())
}
