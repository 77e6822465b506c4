//! Satellites: created by the API, the demo seed and the CLI alike, edited as JSON merge
//! patches (RFC 7396) over the document their creation accepted, deleted where nothing depends.
//! Each change is audited in its write transaction, which the use case owns.
use crate::app::tles::add_tle;
use crate::app::AppError;
use crate::app::AppResult;
use crate::db;
use crate::db::audit;
use crate::db::satellites::SatelliteRow;
use crate::db::Role;
use crate::db::User;
use crate::db::{Pool, Tx};
use crate::domain::patched;
use crate::domain::satellites;
use crate::domain::satellites::guarded_changes;
use crate::domain::satellites::member_of;
use crate::domain::satellites::Gains;
use crate::domain::satellites::SatelliteIn;
use crate::domain::uplinks::Limits;
use crate::domain::RuleError;
use estimator::orbit::Tle;
use estimator::pipeline::Satellite;
use serde_json::Value;

/// Creates a satellite for `actor`: below admin, what only an admin sets (the uplink
/// `limits`, the noise figures the run gates scale with, the on-board `gains`) may only be
/// left at its defaults (403 naming the member otherwise), then [`store_satellite`], in one
/// write transaction.
pub async fn create_satellite(
    pool: &Pool,
    actor: &User,
    input: SatelliteIn,
    tles: &[&str],
) -> AppResult<i64> {
    let mut tx = db::begin_write(pool).await?;
    let input = input.validated()?;
    if actor.role < db::Role::Admin {
        let changes = satellites::guarded_changes(&input.with_guarded_defaults(), &input);
        if let Some(first) = changes.first() {
            let member = satellites::member_of(first);
            return Err(RuleError::forbidden(format!(
                "setting a satellite's `{member}` needs the admin role (the uplink limits, the noise figures the run gates scale with and the on-board gains are an admin's, or a sent package's); leave it out to take the default"
            ))
            .field(member).into());
        }
    }
    let id = store_satellite(&mut tx, actor.id, input, tles).await?;
    tx.commit().await?;
    Ok(id)
}

/// 409 naming `callsign` when another satellite than `except` has this callsign: a package is
/// addressed by it, so two satellites sharing one would let a twin's package reach the real one.
async fn callsign_free(tx: &mut Tx<'_>, call: Option<&str>, except: Option<i64>) -> AppResult<()> {
    let Some(call) = call else { return Ok(()) };
    if let Some(other) = db::satellites::with_callsign(tx, call, except).await? {
        return Err(RuleError::conflict(format!(
            "satellite {other} already has the callsign {call}: packages are addressed by it"
        ))
        .field("callsign")
        .existing_id(other)
        .into());
    }
    Ok(())
}

/// 409 naming `norad_id` and the satellite that has it when another satellite than `except`
/// has this NORAD id (the database would refuse it too, but in words that cannot name which).
async fn norad_free(tx: &mut Tx<'_>, norad: Option<u64>, except: Option<i64>) -> AppResult<()> {
    let Some(norad) = norad else { return Ok(()) };
    if let Some(other) = db::satellites::with_norad(tx, norad as i64, except).await? {
        return Err(RuleError::conflict(format!(
            "a satellite with NORAD id {norad} exists already (id {other})"
        ))
        .field("norad_id")
        .existing_id(other)
        .into());
    }
    Ok(())
}

/// The row a validated satellite document is stored as.
pub fn stored_satellite(input: &SatelliteIn) -> AppResult<db::satellites::NewSatellite<'_>> {
    Ok(db::satellites::NewSatellite {
        name: &input.name,
        norad_id: input.norad_id.map(|n| n as i64),
        callsign: input.callsign.as_deref(),
        params: serde_json::to_string(&input.params()).map_err(AppError::internal)?,
        gains: input
            .gains
            .as_ref()
            .map(serde_json::to_string)
            .transpose()
            .map_err(AppError::internal)?,
        limits: input
            .limits
            .as_ref()
            .map(serde_json::to_string)
            .transpose()
            .map_err(AppError::internal)?,
    })
}

/// Validates and stores a satellite with its TLEs in the caller's transaction; returns its id.
/// No role check: the HTTP path goes through [`create_satellite`]; the demo seed
/// (`app::passes::seed_demo`) calls this as its admin. The audit names the satellite and every
/// admin-only value set away from its default (`limits.max_k_omega: 1000000.0 → 5.0`, …).
pub(super) async fn store_satellite(
    tx: &mut Tx<'_>,
    user: i64,
    input: SatelliteIn,
    tles: &[&str],
) -> AppResult<i64> {
    let input = input.validated()?;
    norad_free(tx, input.norad_id, None).await?;
    callsign_free(tx, input.callsign.as_deref(), None).await?;
    let new = stored_satellite(&input)?;
    let id = db::satellites::insert(tx, &new).await?;
    for t in tles {
        add_tle(tx, id, &Tle::parse(t)?).await?;
    }
    let object = format!("satellite/{id}");
    let mut detail = input.name.clone();
    for c in satellites::guarded_changes(&input.with_guarded_defaults(), &input) {
        detail.push_str(&format!("; {c}"));
    }
    audit(tx, Some(user), "satellite.create", &object, Some(&detail)).await?;
    Ok(id)
}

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
pub(crate) fn members(patch: &Value) -> String {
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
/// held and every guarded value's old → new. One write transaction.
pub async fn patch_satellite(
    pool: &Pool,
    user: &db::User,
    id: i64,
    patch: &Value,
) -> AppResult<()> {
    let mut write = db::begin_write(pool).await?;
    let tx = &mut write;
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
    if new.norad_id != current.norad_id {
        norad_free(tx, new.norad_id, Some(id)).await?;
    }
    if new.callsign != row.callsign {
        crate::app::satellites::callsign_free(tx, new.callsign.as_deref(), Some(id)).await?;
    }
    let stored = crate::app::satellites::stored_satellite(&new)?;
    db::satellites::update(tx, id, &stored).await?;
    let object = format!("satellite/{id}");
    let mut detail = members(patch);
    for c in &guarded {
        detail.push_str(&format!("; {c}"));
    }
    audit(tx, Some(user.id), "satellite.edit", &object, Some(&detail)).await?;
    write.commit().await?;
    Ok(())
}

/// Deletes a satellite that has no TLEs, passes or packages, in one write transaction.
pub async fn delete_satellite(pool: &Pool, user: i64, id: i64) -> AppResult<()> {
    let mut write = db::begin_write(pool).await?;
    let tx = &mut write;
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
    write.commit().await?;
    Ok(())
}
