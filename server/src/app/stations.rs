//! Ground stations: created, edited as JSON merge patches, deleted where nothing depends; each
//! in one write transaction of its own, audited in it.
use crate::app::satellites::members;
use crate::app::AppResult;
use crate::db;
use crate::db::audit;
use crate::db::Pool;
use crate::domain::patched;
use crate::domain::stations::StationIn;
use crate::domain::RuleError;
use serde_json::Value;

/// Stores a validated ground station, audited, in one write transaction.
pub async fn store_station(pool: &Pool, user: i64, input: &StationIn) -> AppResult<i64> {
    let mut write = db::begin_write(pool).await?;
    let tx = &mut write;
    let id = db::stations::insert(tx, input).await?;
    let object = format!("station/{id}");
    audit(tx, Some(user), "station.create", &object, Some(&input.name)).await?;
    write.commit().await?;
    Ok(id)
}

/// Edits a station.
pub async fn patch_station(pool: &Pool, user: i64, id: i64, patch: &Value) -> AppResult<StationIn> {
    let mut write = db::begin_write(pool).await?;
    let tx = &mut write;
    let row = db::stations::by_id_in(tx, id)
        .await?
        .ok_or_else(|| RuleError::not_found(&format!("station {id}")))?;
    let current = StationIn {
        name: row.name,
        lat_deg: row.lat_deg,
        lon_deg: row.lon_deg,
        alt_m: row.alt_m,
        min_elevation_deg: row.min_elevation_deg,
        callsign: row.callsign,
    };
    let new = patched(&current, patch)?.validated()?;
    db::stations::update(tx, id, &new).await?;
    audit(
        tx,
        Some(user),
        "station.edit",
        &format!("station/{id}"),
        Some(&members(patch)),
    )
    .await?;
    write.commit().await?;
    Ok(new)
}

/// Deletes a station no pass was received by.
pub async fn delete_station(pool: &Pool, user: i64, id: i64) -> AppResult<()> {
    let mut write = db::begin_write(pool).await?;
    let tx = &mut write;
    let passes = db::stations::passes_of(tx, id).await?;
    if passes > 0 {
        return Err(RuleError::conflict(format!(
            "station {id} received {passes} passes: it stays"
        ))
        .into());
    }
    // Its tokens (revoked ones too) say who posted as it: they stay, and the station with them.
    let tokens: i64 = sqlx::query_scalar("SELECT count(*) FROM tokens WHERE station_id = $1")
        .bind(id)
        .fetch_one(&mut **tx)
        .await
        .map_err(db::DbError::from)?;
    if tokens > 0 {
        return Err(
            RuleError::conflict(format!("station {id} has {tokens} tokens: it stays")).into(),
        );
    }
    if !db::stations::delete(tx, id).await? {
        return Err(RuleError::not_found(&format!("station {id}")).into());
    }
    audit(
        tx,
        Some(user),
        "station.delete",
        &format!("station/{id}"),
        None,
    )
    .await?;
    write.commit().await?;
    Ok(())
}
