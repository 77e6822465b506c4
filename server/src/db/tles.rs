//! TLEs of the satellites.
use super::{now, DbResult, Page, Tx};
use crate::db::Pool;
use estimator::orbit::Tle;
use serde::Serialize;
use std::time::{Duration, Instant};

#[derive(Debug, Clone, Serialize, sqlx::FromRow, utoipa::ToSchema)]
pub struct TleRow {
    pub id: i64,
    pub name: Option<String>,
    pub line1: String,
    pub line2: String,
    pub epoch_utc: String,
}

impl TleRow {
    /// The TLE, parsed (the one place a stored TLE becomes a [`Tle`]).
    pub fn parse(&self) -> estimator::Result<Tle> {
        tle_of(self.name.as_deref(), &self.line1, &self.line2)
    }
}

/// A TLE from stored columns (a name line of `SAT` when none was stored).
pub fn tle_of(name: Option<&str>, line1: &str, line2: &str) -> estimator::Result<Tle> {
    Tle::parse(&format!("{}\n{line1}\n{line2}", name.unwrap_or("SAT")))
}

/// Stores a TLE unless the satellite has it already; its id when it was new.
pub async fn insert(tx: &mut Tx<'_>, satellite_id: i64, tle: &Tle) -> DbResult<Option<i64>> {
    sqlx::query_scalar("INSERT INTO tles (satellite_id, name, line1, line2, epoch_utc, created_at) VALUES ($1, $2, $3, $4, $5, $6) ON CONFLICT (satellite_id, line1, line2) DO NOTHING RETURNING id")
        .bind(satellite_id)
        .bind(&tle.name)
        .bind(&tle.line1)
        .bind(&tle.line2)
        .bind(estimator::time::format_utc(&tle.epoch()))
        .bind(now())
        .fetch_optional(&mut **tx)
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

/// Stores `tles` for a satellite, `batch` per write transaction (each audited as
/// `tle.upload`), calling `between` after each commit; the ids of the new ones (duplicates are
/// ignored). Each batch is atomic; the upload as a whole is not: when a batch fails, the ones
/// before it stay stored, and the same upload sent again stores only what is missing. Between
/// two batches the write lock stays free for a while ([`BATCH_GAP`]).
pub async fn insert_batched<F, Fut>(
    pool: &Pool,
    satellite_id: i64,
    user_id: Option<i64>,
    tles: &[Tle],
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
            ids.extend(insert(&mut tx, satellite_id, t).await?);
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
    sqlx::query_as("SELECT id, name, line1, line2, epoch_utc FROM tles WHERE satellite_id = $1 AND ($2 IS NULL OR epoch_utc >= $2) AND ($3 IS NULL OR epoch_utc < $3) AND ($4 IS NULL OR epoch_utc < $4 OR (epoch_utc = $4 AND id < $5)) ORDER BY epoch_utc DESC, id DESC LIMIT $6")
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
    sqlx::query_as("SELECT id, name, line1, line2, epoch_utc FROM tles WHERE id = $1")
        .bind(id)
        .fetch_one(pool)
        .await
        .map_err(Into::into)
}

/// The satellite's newest TLE.
pub async fn newest(pool: &Pool, satellite_id: i64) -> DbResult<Option<TleRow>> {
    sqlx::query_as("SELECT id, name, line1, line2, epoch_utc FROM tles WHERE satellite_id = $1 ORDER BY epoch_utc DESC LIMIT 1")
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
        let ids = insert_batched(&pool, sat, None, &all, 500, move |i| {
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
        let again = insert_batched(&pool, sat, None, &all, 500, |_| async {})
            .await
            .unwrap();
        assert!(again.is_empty());
    }
}
