//! A satellite's TLEs: added once each (the NORAD id must be the satellite's), deleted where
//! no run used them.
use crate::app::AppResult;
use crate::db;
use crate::db::audit;
use crate::db::Tx;
use crate::domain::RuleError;
use estimator::orbit::Tle;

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

/// Adds a TLE to a satellite after checking its NORAD id; its id when it was new.
pub async fn add_tle(tx: &mut Tx<'_>, satellite_id: i64, tle: &Tle) -> AppResult<Option<i64>> {
    let norad = db::satellites::norad_of(tx, satellite_id)
        .await?
        .ok_or_else(|| RuleError::not_found(&format!("satellite {satellite_id}")))?;
    check_tle_norad(norad, tle, 0)?;
    Ok(db::tles::insert(tx, satellite_id, tle).await?)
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
