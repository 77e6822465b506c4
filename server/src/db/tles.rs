//! TLEs of the satellites, and OMM element sets kept as they came (`omm`), with the mission's
//! TLE feed (`tle_source`).
use super::{now, DbResult, Page, Tx};
use crate::db::Pool;
use estimator::orbit::Tle;
use serde::{Serialize, Serializer};
use std::time::{Duration, Instant};

/// The columns of a [`TleRow`].
pub const COLUMNS: &str = "id, name, line1, line2, epoch_utc, omm";

#[derive(Debug, Clone, Serialize, sqlx::FromRow)]
pub struct TleRow {
    pub id: i64,
    pub name: Option<String>,
    /// The elements in the TLE layout; `null` for an OMM element set that does not fit it (a
    /// NORAD id above 99 999).
    pub line1: Option<String>,
    pub line2: Option<String>,
    pub epoch_utc: String,
    /// The OMM (CelesTrak JSON keywords, full precision) when the elements came as OMM: the
    /// orbit is propagated from it, `line1`/`line2` are then its rounded TLE layout.
    #[serde(serialize_with = "omm_object")]
    pub omm: Option<String>,
}

/// The stored OMM text as the JSON object it is.
pub fn omm_object<S: Serializer>(omm: &Option<String>, s: S) -> Result<S::Ok, S::Error> {
    let raw = omm
        .as_deref()
        .and_then(|t| serde_json::value::RawValue::from_string(t.to_string()).ok());
    raw.serialize(s)
}

impl TleRow {
    /// The orbit, parsed (the one place a stored element set becomes a [`Tle`]).
    pub fn parse(&self) -> estimator::Result<Tle> {
        tle_of(
            self.name.as_deref(),
            self.line1.as_deref(),
            self.line2.as_deref(),
            self.omm.as_deref(),
        )
    }
}

/// The orbit of stored columns: from the OMM when there is one (its full precision, any
/// catalogue number), else from the lines (a name line of `SAT` when none was stored).
pub fn tle_of(
    name: Option<&str>,
    line1: Option<&str>,
    line2: Option<&str>,
    omm: Option<&str>,
) -> estimator::Result<Tle> {
    if let Some(omm) = omm {
        let elements: sgp4::Elements =
            serde_json::from_str(omm).map_err(|e| estimator::Error::BadTleText {
                reason: format!("the stored OMM does not read: {e}"),
            })?;
        return Tle::from_elements(elements);
    }
    let (Some(line1), Some(line2)) = (line1, line2) else {
        return Err(estimator::Error::BadTleText {
            reason: "the stored element set has neither lines nor an OMM".into(),
        });
    };
    Tle::parse(&format!("{}\n{line1}\n{line2}", name.unwrap_or("SAT")))
}

/// The OMM JSON of an element set (the `sgp4` crate's keywords, floats written to round-trip)
/// and its SHA-256 (hex): what an OMM row stores and is unique by.
pub fn omm_text(tle: &Tle) -> (String, String) {
    use sha2::Digest;
    let text = serde_json::to_string(&tle.elements).unwrap_or_default();
    let hash = hex::encode(sha2::Sha256::digest(text.as_bytes()));
    (text, hash)
}

/// Stores a TLE unless the satellite has it already; its id when it was new. An orbit without
/// lines (from OMM elements that do not fit them) is stored as OMM.
pub async fn insert(tx: &mut Tx<'_>, satellite_id: i64, tle: &Tle) -> DbResult<Option<i64>> {
    insert_as(tx, satellite_id, tle, !tle.has_lines()).await
}

/// Stores an element set unless the satellite has it already (the same lines, or the same
/// OMM); its id when it was new. `omm`: keep the elements as OMM (they came so), and the
/// lines too where they fit.
pub async fn insert_as(
    tx: &mut Tx<'_>,
    satellite_id: i64,
    tle: &Tle,
    omm: bool,
) -> DbResult<Option<i64>> {
    let (text, hash) = omm.then(|| omm_text(tle)).unzip();
    let lines = tle.has_lines();
    // No conflict target: the lines' UNIQUE and the OMM's alike.
    sqlx::query_scalar("INSERT INTO tles (satellite_id, name, line1, line2, epoch_utc, created_at, omm, omm_sha256) VALUES ($1, $2, $3, $4, $5, $6, $7, $8) ON CONFLICT DO NOTHING RETURNING id")
        .bind(satellite_id)
        .bind(&tle.name)
        .bind(lines.then_some(tle.line1.as_str()))
        .bind(lines.then_some(tle.line2.as_str()))
        .bind(estimator::time::format_utc(&tle.epoch()))
        .bind(now())
        .bind(text)
        .bind(hash)
        .fetch_optional(&mut **tx)
        .await
        .map_err(Into::into)
}

/// Whether the satellite has an element set of this epoch (as stored, to the millisecond).
pub async fn has_epoch(tx: &mut Tx<'_>, satellite_id: i64, epoch_utc: &str) -> DbResult<bool> {
    let n: i64 =
        sqlx::query_scalar("SELECT count(*) FROM tles WHERE satellite_id = $1 AND epoch_utc = $2")
            .bind(satellite_id)
            .bind(epoch_utc)
            .fetch_one(&mut **tx)
            .await?;
    Ok(n > 0)
}

/// The mission's TLE feed: a URL with `{norad}`, and when it is fetched.
#[derive(Debug, Clone, Serialize, sqlx::FromRow)]
pub struct TleSourceRow {
    /// `{norad}` stands for each satellite's NORAD id.
    pub url: String,
    pub set_by: Option<String>,
    pub set_at: String,
    /// When the periodic fetch is due next (`null`: at the next check).
    pub next_fetch_at: Option<String>,
    /// When it was last fetched (by the job or on request).
    pub last_fetch_at: Option<String>,
}

pub async fn source(pool: &Pool) -> DbResult<Option<TleSourceRow>> {
    sqlx::query_as("SELECT s.url, u.name AS set_by, s.set_at, s.next_fetch_at, s.last_fetch_at FROM tle_source s LEFT JOIN users u ON u.id = s.set_by WHERE s.id = 1")
        .fetch_optional(pool)
        .await
        .map_err(Into::into)
}

/// Sets the feed's URL (due at once), or removes the feed (`None`).
pub async fn set_source(tx: &mut Tx<'_>, url: Option<&str>, by: i64) -> DbResult<()> {
    match url {
        Some(url) => sqlx::query("INSERT INTO tle_source (id, url, set_by, set_at) VALUES (1, $1, $2, $3) ON CONFLICT (id) DO UPDATE SET url = excluded.url, set_by = excluded.set_by, set_at = excluded.set_at, next_fetch_at = NULL")
            .bind(url)
            .bind(by)
            .bind(now())
            .execute(&mut **tx)
            .await?,
        None => sqlx::query("DELETE FROM tle_source WHERE id = 1")
            .execute(&mut **tx)
            .await?,
    };
    Ok(())
}

/// Claims the periodic fetch when it is due at `at`, moving it to `next`: the URL when this
/// caller won (one UPDATE, so that of several instances exactly one fetches each period).
pub async fn claim_fetch(pool: &Pool, at: &str, next: &str) -> DbResult<Option<String>> {
    let mut tx = super::begin_write(pool).await?;
    let url: Option<String> = sqlx::query_scalar("UPDATE tle_source SET next_fetch_at = $2 WHERE id = 1 AND (next_fetch_at IS NULL OR next_fetch_at <= $1) RETURNING url")
        .bind(at)
        .bind(next)
        .fetch_optional(&mut *tx)
        .await?;
    tx.commit().await?;
    Ok(url)
}

/// Notes that the feed was fetched at `at`.
pub async fn fetched(tx: &mut Tx<'_>, at: &str) -> DbResult<()> {
    sqlx::query("UPDATE tle_source SET last_fetch_at = $1 WHERE id = 1")
        .bind(at)
        .execute(&mut **tx)
        .await?;
    Ok(())
}

/// The satellites the feed is fetched for, (id, name, NORAD id), in id order: those with a
/// NORAD id.
pub async fn fed_satellites(pool: &Pool) -> DbResult<Vec<(i64, String, i64)>> {
    sqlx::query_as(
        "SELECT id, name, norad_id FROM satellites WHERE norad_id IS NOT NULL ORDER BY id",
    )
    .fetch_all(pool)
    .await
    .map_err(Into::into)
}

/// TLEs of one upload stored per write transaction. SQLite has one write lock: 100 000 TLEs in
/// one transaction held it for 8 s (security review F15), near the 10 s busy timeout after
/// which every other write (a login, an approval, a frame) answers 503. 500 take a few tens of
/// milliseconds, and the lock is free for the others between batches.
pub const UPLOAD_BATCH: usize = 500;

/// How long the lock is left free after a batch: as long as the batch held it, within these
/// bounds. Committing and at once beginning the next batch would leave it free for
/// microseconds, and another writer waiting in SQLite's busy handler (which sleeps between
/// tries, up to 100 ms at a time) would almost never get it: measured, a station create waited
/// 1.5 s of a 1.7 s upload so. Half the time free costs a large upload twice its time.
const BATCH_GAP: (Duration, Duration) = (Duration::from_millis(10), Duration::from_millis(100));

/// Stores `tles` for a satellite (as OMM when `omm`: see [`insert_as`]), `batch` per write transaction (each audited as
/// `tle.upload`), calling `between` after each commit; the ids of the new ones (duplicates are
/// ignored). Each batch is atomic; the upload as a whole is not: when a batch fails, the ones
/// before it stay stored, and the same upload sent again stores only what is missing. Between
/// two batches the write lock stays free for a while ([`BATCH_GAP`]).
pub async fn insert_batched<F, Fut>(
    pool: &Pool,
    satellite_id: i64,
    user_id: Option<i64>,
    tles: &[Tle],
    omm: bool,
    batch: usize,
    mut between: F,
) -> DbResult<Vec<i64>>
where
    F: FnMut(usize) -> Fut,
    Fut: std::future::Future<Output = ()>,
{
    let mut ids = Vec::new();
    let mut gap = BATCH_GAP.0;
    let batches = tles.len().div_ceil(batch.max(1));
    let object = format!("satellite/{satellite_id}");
    for (i, chunk) in tles.chunks(batch.max(1)).enumerate() {
        if i > 0 {
            tokio::time::sleep(gap).await;
        }
        let held = Instant::now();
        let mut tx = super::begin_write(pool).await?;
        let before = ids.len();
        for t in chunk {
            ids.extend(insert_as(&mut tx, satellite_id, t, omm).await?);
        }
        let detail = format!(
            "{} new of {} (batch {} of {batches}, {} TLEs in the upload)",
            ids.len() - before,
            chunk.len(),
            i + 1,
            tles.len()
        );
        super::audit(&mut tx, user_id, "tle.upload", &object, Some(&detail)).await?;
        tx.commit().await?;
        gap = held.elapsed().clamp(BATCH_GAP.0, BATCH_GAP.1);
        between(i + 1).await;
    }
    Ok(ids)
}

/// A page of the satellite's TLEs, newest epoch first (ties by id), with epochs within the
/// page's time range (one query).
pub async fn list(
    pool: &Pool,
    satellite_id: i64,
    page: &Page<(String, i64)>,
) -> DbResult<Vec<TleRow>> {
    let (after_epoch, after_id) = page.after.clone().unzip();
    sqlx::query_as(&format!("SELECT {COLUMNS} FROM tles WHERE satellite_id = $1 AND ($2 IS NULL OR epoch_utc >= $2) AND ($3 IS NULL OR epoch_utc < $3) AND ($4 IS NULL OR epoch_utc < $4 OR (epoch_utc = $4 AND id < $5)) ORDER BY epoch_utc DESC, id DESC LIMIT $6"))
        .bind(satellite_id)
        .bind(&page.from)
        .bind(&page.to)
        .bind(after_epoch)
        .bind(after_id)
        .bind(page.fetch())
        .fetch_all(pool)
        .await
        .map_err(Into::into)
}

pub async fn by_id(pool: &Pool, id: i64) -> DbResult<TleRow> {
    sqlx::query_as(&format!("SELECT {COLUMNS} FROM tles WHERE id = $1"))
        .bind(id)
        .fetch_one(pool)
        .await
        .map_err(Into::into)
}

/// The satellite's newest TLE.
pub async fn newest(pool: &Pool, satellite_id: i64) -> DbResult<Option<TleRow>> {
    sqlx::query_as(&format!(
        "SELECT {COLUMNS} FROM tles WHERE satellite_id = $1 ORDER BY epoch_utc DESC LIMIT 1"
    ))
    .bind(satellite_id)
    .fetch_optional(pool)
    .await
    .map_err(Into::into)
}

/// `id` if it is a TLE of the satellite.
pub async fn of_satellite(tx: &mut Tx<'_>, id: i64, satellite_id: i64) -> DbResult<Option<i64>> {
    sqlx::query_scalar("SELECT id FROM tles WHERE id = $1 AND satellite_id = $2")
        .bind(id)
        .bind(satellite_id)
        .fetch_optional(&mut **tx)
        .await
        .map_err(Into::into)
}

/// The satellite's TLE whose epoch is nearest `at`.
pub async fn nearest(
    tx: &mut Tx<'_>,
    satellite_id: i64,
    at: Option<&str>,
) -> DbResult<Option<i64>> {
    let tles: Vec<(i64, String)> =
        sqlx::query_as("SELECT id, epoch_utc FROM tles WHERE satellite_id = $1 ORDER BY id")
            .bind(satellite_id)
            .fetch_all(&mut **tx)
            .await?;
    Ok(pick_nearest(&tles, at).map(|(id, _)| id))
}

/// The satellite's TLEs as (id, epoch), in id order: what [`pick_nearest`] chooses from.
pub async fn epochs(pool: &Pool, satellite_id: i64) -> DbResult<Vec<(i64, String)>> {
    sqlx::query_as("SELECT id, epoch_utc FROM tles WHERE satellite_id = $1 ORDER BY id")
        .bind(satellite_id)
        .fetch_all(pool)
        .await
        .map_err(Into::into)
}

/// The (id, epoch) of `tles` whose epoch is nearest `at` (the first of equals; any one when
/// `at` is `None`): the TLE a run of a pass starting at `at` takes unless told another.
/// Chosen here rather than in SQL: the backends have no common date arithmetic.
pub fn pick_nearest<'a>(tles: &'a [(i64, String)], at: Option<&str>) -> Option<(i64, &'a str)> {
    let at = at.and_then(|t| estimator::time::parse_utc(t).ok());
    let distance = |epoch: &str| match (at, estimator::time::parse_utc(epoch)) {
        (Some(at), Ok(e)) => (e - at).num_milliseconds().unsigned_abs(),
        _ => u64::MAX,
    };
    tles.iter()
        .min_by_key(|(_, epoch)| distance(epoch))
        .map(|(id, epoch)| (*id, epoch.as_str()))
}

/// The satellite of a TLE and how many runs used it.
pub async fn usage(tx: &mut Tx<'_>, id: i64) -> DbResult<Option<(i64, i64)>> {
    sqlx::query_as("SELECT satellite_id, (SELECT count(*) FROM runs WHERE tle_id = $1) FROM tles WHERE id = $1")
        .bind(id)
        .fetch_optional(&mut **tx)
        .await
        .map_err(Into::into)
}

/// Deletes a TLE; whether it existed.
pub async fn delete(tx: &mut Tx<'_>, id: i64) -> DbResult<bool> {
    let n = sqlx::query("DELETE FROM tles WHERE id = $1")
        .bind(id)
        .execute(&mut **tx)
        .await?
        .rows_affected();
    Ok(n == 1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::{Arc, Mutex};

    /// `n` (at most 10 000) distinct TLEs of SiriusSat-1: the preset's lines with element
    /// set numbers 0, 1, … (line 1, columns 65–68) and their checksums.
    fn tles(n: usize) -> Vec<Tle> {
        let (_, text) = crate::domain::satellites::preset("siriussat-1").unwrap();
        let base = Tle::parse(text).unwrap();
        let sum = |l: &str| {
            l.bytes()
                .map(|b| match b {
                    b'0'..=b'9' => u32::from(b - b'0'),
                    b'-' => 1,
                    _ => 0,
                })
                .sum::<u32>()
                % 10
        };
        (0..n)
            .map(|k| {
                let l1 = format!("{}{k:04}", &base.line1[..64]);
                let l1 = format!("{l1}{}", sum(&l1));
                Tle::parse(&format!("SIRIUSSAT-1\n{l1}\n{}", base.line2)).unwrap()
            })
            .collect()
    }

    /// F15 of the security review: a bulk upload stores in transactions of `batch`, and
    /// between two of them the write lock is free (another connection's write transaction
    /// starts at once) and what was stored is visible. One transaction for the whole upload,
    /// as before, never lets `between` run while TLEs are still to be stored, so the counts
    /// seen there would not grow batch by batch.
    #[tokio::test]
    async fn a_bulk_upload_releases_the_write_lock_between_batches() {
        let dir = tempfile::tempdir().unwrap();
        let pool = super::super::open(dir.path().join("t.db").to_str().unwrap())
            .await
            .unwrap();
        let mut tx = super::super::begin_write(&pool).await.unwrap();
        let sat = super::super::satellites::NewSatellite {
            name: "SAT",
            norad_id: Some(43595),
            callsign: None,
            params: "{}".into(),
            gains: None,
            limits: None,
        };
        let sat = super::super::satellites::insert(&mut tx, &sat)
            .await
            .unwrap();
        tx.commit().await.unwrap();
        let all = tles(1_250);
        let seen = Arc::new(Mutex::new(Vec::new()));
        let (p, log) = (pool.clone(), seen.clone());
        let ids = insert_batched(&pool, sat, None, &all, false, 500, move |i| {
            let (p, log) = (p.clone(), log.clone());
            async move {
                let t = Instant::now();
                let mut other = super::super::begin_write(&p).await.unwrap();
                let waited = t.elapsed();
                let stored: i64 = sqlx::query_scalar("SELECT count(*) FROM tles")
                    .fetch_one(&mut *other)
                    .await
                    .unwrap();
                other.rollback().await.unwrap();
                log.lock().unwrap().push((i, stored, waited));
            }
        })
        .await
        .unwrap();
        assert_eq!(ids.len(), 1_250, "every TLE distinct and stored");
        let seen = seen.lock().unwrap().clone();
        let counts: Vec<(usize, i64)> = seen.iter().map(|(i, n, _)| (*i, *n)).collect();
        assert_eq!(counts, [(1, 500), (2, 1_000), (3, 1_250)]);
        for (_, _, waited) in &seen {
            assert!(*waited < Duration::from_millis(500), "{seen:?}");
        }
        let audits: i64 =
            sqlx::query_scalar("SELECT count(*) FROM audit WHERE action = 'tle.upload'")
                .fetch_one(&pool)
                .await
                .unwrap();
        assert_eq!(audits, 3, "one audit entry a batch");
        // The same upload again stores nothing new (a retry after a failed batch is safe).
        let again = insert_batched(&pool, sat, None, &all, false, 500, |_| async {})
            .await
            .unwrap();
        assert!(again.is_empty());
    }
}
