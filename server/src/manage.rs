//! Editing and deleting what a mission is made of: stations, satellites and TLEs. Edits are
//! JSON merge patches (RFC 7396) over the document the API accepts on creation, so every rule
//! of creation holds for an edit too; deletes are refused (409, saying what depends) where
//! something refers to the thing. Each change is audited in its transaction.
use crate::app::{AppError, AppResult};
use crate::db::Role;
use crate::db::{self, audit, satellites::SatelliteRow, Tx};
use crate::domain::patched;
use crate::domain::satellites::{guarded_changes, member_of, Gains, SatelliteIn};
use crate::domain::stations::StationIn;
use crate::domain::uplinks::Limits;
use crate::domain::RuleError;
use estimator::pipeline::Satellite;
use serde_json::Value;

/// A stored satellite as the document its creation accepted.
pub fn satellite_document(r: &SatelliteRow) -> AppResult<SatelliteIn> {
    let p: Satellite = serde_json::from_str(&r.params).map_err(AppError::internal)?;
    let limits: Option<Limits> = r
        .limits
        .as_deref()
        .map(serde_json::from_str)
        .transpose()
        .map_err(AppError::internal)?;
    Ok(SatelliteIn {
        name: r.name.clone(),
        norad_id: r.norad_id.map(|n| n as u64),
        callsign: r.callsign.clone(),
        inertia_kgm2: p.inertia_kgm2,
        dipole_max_am2: p.dipole_max_am2,
        mag_noise_nt: p.mag_noise_nt,
        gyro_noise_dps: p.gyro_noise_dps,
        gains: Gains::from_column(r.gains.as_deref()),
        limits,
    })
}

/// The members of a patch, for the audit.
fn members(patch: &Value) -> String {
    patch
        .as_object()
        .map(|o| o.keys().cloned().collect::<Vec<_>>().join(", "))
        .unwrap_or_default()
}

/// Edits a satellite. What the uplink gate and the run gates take as given needs an admin:
/// the `limits`, the noise figures and the on-board `gains` (403 naming the member when a
/// lower role would change one; a patch that leaves them as they are is an operator's). The
/// NORAD id is fixed once TLEs are stored (they are checked against it); the callsign is
/// unique among satellites (409 naming `callsign`). The audit says which members the patch
/// held and every guarded value's old → new.
pub async fn patch_satellite(
    tx: &mut Tx<'_>,
    user: &db::User,
    id: i64,
    patch: &Value,
) -> AppResult<()> {
    let row = db::satellites::by_id_in(tx, id)
        .await?
        .ok_or_else(|| RuleError::not_found(&format!("satellite {id}")))?;
    let current = satellite_document(&row)?;
    let new = patched(&current, patch)?.validated()?;
    let guarded = guarded_changes(&current, &new);
    if let Some(first) = guarded.first().filter(|_| user.role < Role::Admin) {
        let member = member_of(first);
        return Err(RuleError::forbidden(format!(
            "changing a satellite's `{member}` needs the admin role (the uplink limits, the noise figures the run gates scale with and the on-board gains are an admin's, or a sent package's)"
        ))
        .field(member).into());
    }
    let (tles, _, _) = db::satellites::dependents(tx, id).await?;
    if new.norad_id != current.norad_id && tles > 0 {
        return Err(RuleError::conflict(format!(
            "satellite {id} has {tles} TLEs for NORAD {:?}: its NORAD id stays",
            current.norad_id
        ))
        .field("norad_id")
        .into());
    }
    if new.callsign != row.callsign {
        crate::service::callsign_free(tx, new.callsign.as_deref(), Some(id)).await?;
    }
    let stored = crate::service::stored_satellite(&new)?;
    db::satellites::update(tx, id, &stored).await?;
    let object = format!("satellite/{id}");
    let mut detail = members(patch);
    for c in &guarded {
        detail.push_str(&format!("; {c}"));
    }
    audit(tx, Some(user.id), "satellite.edit", &object, Some(&detail)).await?;
    Ok(())
}

/// Deletes a satellite that has no TLEs, passes or packages.
pub async fn delete_satellite(tx: &mut Tx<'_>, user: i64, id: i64) -> AppResult<()> {
    let (tles, passes, uplinks) = db::satellites::dependents(tx, id).await?;
    if tles + passes + uplinks > 0 {
        return Err(RuleError::conflict(format!(
            "satellite {id} has {tles} TLEs, {passes} passes and {uplinks} uplink packages: delete what can be deleted first; passes and packages stay"
        )).into());
    }
    if !db::satellites::delete(tx, id).await? {
        return Err(RuleError::not_found(&format!("satellite {id}")).into());
    }
    audit(
        tx,
        Some(user),
        "satellite.delete",
        &format!("satellite/{id}"),
        None,
    )
    .await?;
    Ok(())
}

/// Edits a station.
pub async fn patch_station(
    tx: &mut Tx<'_>,
    user: i64,
    id: i64,
    patch: &Value,
) -> AppResult<StationIn> {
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
    Ok(new)
}

/// Deletes a station no pass was received by.
pub async fn delete_station(tx: &mut Tx<'_>, user: i64, id: i64) -> AppResult<()> {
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
    Ok(())
}

/// Deletes a TLE no run used.
pub async fn delete_tle(tx: &mut Tx<'_>, user: i64, id: i64) -> AppResult<()> {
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
    Ok(())
}
