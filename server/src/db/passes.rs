//! Passes: their uploads kept verbatim, their samples and frames.
use super::{now, DbResult, Page, Tx};
use crate::db::Pool;
use crate::domain::runs::RunStatus;
use estimator::telemetry::{Sample, Telemetry};
use estimator::time::{format_utc, parse_utc};

/// A pass with its frame counts by kind (JSON object text) and its latest run, in one row.
#[derive(Debug, Clone, sqlx::FromRow)]
pub struct PassRow {
    pub id: i64,
    pub satellite_id: i64,
    pub station_id: Option<i64>,
    pub format: String,
    pub start_utc: Option<String>,
    pub end_utc: Option<String>,
    pub samples: i64,
    /// 0 or 1 (a flag is an integer on both backends).
    pub has_gyro: i64,
    pub has_dipole: i64,
    pub extra_columns: String,
    pub created_at: String,
    /// A SiDS pass still taking frames: until when (it closes then).
    pub live_until: Option<String>,
    /// `{"kind": count, …}`.
    pub frame_kinds: String,
    pub latest_run_id: Option<i64>,
    pub latest_run_status: Option<RunStatus>,
    /// The latest run's TLE and its epoch.
    pub latest_run_tle_id: Option<i64>,
    pub latest_run_tle_epoch_utc: Option<String>,
    /// The on-board clock's offset (median of reception − on-board) [s], its spread [s] and the
    /// frames it comes from; all `None` without reception times.
    pub clock_offset_s: Option<f64>,
    pub clock_spread_s: Option<f64>,
    pub clock_frames: Option<i64>,
}

impl PassRow {
    /// The clock offset stored with the pass.
    pub fn clock(&self) -> Option<crate::domain::clock::ClockOffset> {
        crate::domain::clock::ClockOffset::stored(
            self.clock_offset_s,
            self.clock_spread_s,
            self.clock_frames,
        )
    }
}

/// The pass columns, the frame counts and the latest run: correlated subqueries of one
/// statement, so that a list of passes is one query. The JSON aggregate is the one part the
/// backends spell differently.
fn pass_select(pool: &Pool) -> String {
    let kinds = if super::is_postgres(pool) {
        "coalesce(json_object_agg(kind, n)::text, '{}')"
    } else {
        "json_group_object(kind, n)"
    };
    format!("SELECT p.id, p.satellite_id, p.station_id, p.format, p.start_utc, p.end_utc, p.samples, p.has_gyro, p.has_dipole, p.extra_columns, p.created_at, p.live_until, p.clock_offset_s, p.clock_spread_s, p.clock_frames,
    (SELECT {kinds} FROM (SELECT kind, count(*) AS n FROM frames f WHERE f.pass_id = p.id GROUP BY kind) k) AS frame_kinds,
    r.id AS latest_run_id, r.status AS latest_run_status, t.id AS latest_run_tle_id, t.epoch_utc AS latest_run_tle_epoch_utc
    FROM passes p LEFT JOIN runs r ON r.id = (SELECT max(id) FROM runs WHERE pass_id = p.id) LEFT JOIN tles t ON t.id = r.tle_id")
}

pub async fn by_id(pool: &Pool, id: i64) -> DbResult<Option<PassRow>> {
    sqlx::query_as(&format!("{} WHERE p.id = $1", pass_select(pool)))
        .bind(id)
        .fetch_optional(pool)
        .await
        .map_err(Into::into)
}

pub async fn exists(pool: &Pool, id: i64) -> DbResult<bool> {
    let n: i64 = sqlx::query_scalar("SELECT count(*) FROM passes WHERE id = $1")
        .bind(id)
        .fetch_one(pool)
        .await?;
    Ok(n > 0)
}

/// A page of the satellite's passes, newest (highest id) first, received by `station` if
/// given, starting (`start_utc`) within the page's time range (one query).
pub async fn list(
    pool: &Pool,
    satellite_id: i64,
    station: Option<i64>,
    page: &Page,
) -> DbResult<Vec<PassRow>> {
    sqlx::query_as(&format!(
        "{} WHERE p.satellite_id = $1 AND ($2 IS NULL OR p.station_id = $2) AND ($3 IS NULL OR p.start_utc >= $3) AND ($4 IS NULL OR p.start_utc < $4) AND ($5 IS NULL OR p.id < $5) ORDER BY p.id DESC LIMIT $6",
        pass_select(pool)
    ))
    .bind(satellite_id)
    .bind(station)
    .bind(&page.from)
    .bind(&page.to)
    .bind(page.after)
    .bind(page.fetch())
    .fetch_all(pool)
    .await
    .map_err(Into::into)
}

/// The pass of the satellite whose upload had these bytes (SHA-256 hex), if any.
pub async fn by_upload_sha256(
    tx: &mut Tx<'_>,
    satellite_id: i64,
    sha256_hex: &str,
) -> DbResult<Option<i64>> {
    sqlx::query_scalar("SELECT p.id FROM uploads u JOIN passes p ON p.id = u.pass_id WHERE u.sha256 = $1 AND p.satellite_id = $2 ORDER BY p.id LIMIT 1")
        .bind(sha256_hex)
        .bind(satellite_id)
        .fetch_optional(&mut **tx)
        .await
        .map_err(Into::into)
}

/// What a new pass row holds.
pub struct NewPass<'a> {
    pub satellite_id: i64,
    pub station_id: Option<i64>,
    pub user_id: i64,
    pub format: &'a str,
    pub telemetry: &'a Telemetry,
    pub clock: Option<&'a crate::domain::clock::ClockOffset>,
}

pub async fn insert(tx: &mut Tx<'_>, p: &NewPass<'_>) -> DbResult<i64> {
    let t = p.telemetry;
    let extra = serde_json::Value::from(t.extra_columns.clone()).to_string();
    let id: i64 = sqlx::query_scalar(
        "INSERT INTO passes (satellite_id, station_id, format, start_utc, end_utc, samples, has_gyro, has_dipole, extra_columns, created_by, created_at) VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11) RETURNING id",
    )
    .bind(p.satellite_id)
    .bind(p.station_id)
    .bind(p.format)
    .bind(t.samples.first().map(|s| format_utc(&s.time)))
    .bind(t.samples.last().map(|s| format_utc(&s.time)))
    .bind(t.samples.len() as i64)
    .bind(i64::from(t.has_gyro))
    .bind(i64::from(t.has_dipole))
    .bind(extra)
    .bind(p.user_id)
    .bind(now())
    .fetch_one(&mut **tx)
    .await?;
    if p.clock.is_some() {
        set_clock(tx, id, p.clock).await?;
    }
    Ok(id)
}

/// The on-board clock offset stored with a pass (`None` when it has none, or there is no
/// such pass), in the caller's transaction: what a run request is checked against.
pub async fn clock(
    tx: &mut Tx<'_>,
    pass_id: i64,
) -> DbResult<Option<crate::domain::clock::ClockOffset>> {
    let row: Option<(Option<f64>, Option<f64>, Option<i64>)> = sqlx::query_as(
        "SELECT clock_offset_s, clock_spread_s, clock_frames FROM passes WHERE id = $1",
    )
    .bind(pass_id)
    .fetch_optional(&mut **tx)
    .await?;
    Ok(row.and_then(|(o, s, n)| crate::domain::clock::ClockOffset::stored(o, s, n)))
}

/// Stores the on-board clock offset of a pass (a live pass, when it closes). A missing one is
/// written as SQL NULLs, never bound: PostgreSQL keeps the parameter types of a statement's
/// first execution on a connection, and a bound NULL there would type the float columns so
/// that a later float is refused ("incorrect binary data format").
pub async fn set_clock(
    tx: &mut Tx<'_>,
    pass_id: i64,
    clock: Option<&crate::domain::clock::ClockOffset>,
) -> DbResult<()> {
    match clock {
        Some(c) => {
            sqlx::query(
                "UPDATE passes SET clock_offset_s = $1, clock_spread_s = $2, clock_frames = $3 WHERE id = $4",
            )
            .bind(c.offset_s)
            .bind(c.spread_s)
            .bind(c.frames as i64)
            .bind(pass_id)
            .execute(&mut **tx)
            .await?
        }
        None => sqlx::query(
            "UPDATE passes SET clock_offset_s = NULL, clock_spread_s = NULL, clock_frames = NULL WHERE id = $1",
        )
        .bind(pass_id)
        .execute(&mut **tx)
        .await?,
    };
    Ok(())
}

/// Keeps the upload verbatim with its SHA-256.
pub async fn insert_upload(
    tx: &mut Tx<'_>,
    pass_id: i64,
    content_type: &str,
    sha256_hex: &str,
    body: &[u8],
) -> DbResult<()> {
    sqlx::query(
        "INSERT INTO uploads (pass_id, content_type, sha256, body) VALUES ($1, $2, $3, $4)",
    )
    .bind(pass_id)
    .bind(content_type)
    .bind(sha256_hex)
    .bind(body)
    .execute(&mut **tx)
    .await?;
    Ok(())
}

/// Sample rows a statement: 13 values a row, well inside SQLite's variable limit.
const SAMPLES_PER_STATEMENT: usize = 500;

/// Stores the samples with multi-row inserts.
pub async fn insert_samples(tx: &mut Tx<'_>, pass_id: i64, samples: &[Sample]) -> DbResult<()> {
    for (chunk_no, chunk) in samples.chunks(SAMPLES_PER_STATEMENT).enumerate() {
        let mut q = String::from("INSERT INTO samples (pass_id, idx, time_utc, mag_x_nt, mag_y_nt, mag_z_nt, gyro_x_dps, gyro_y_dps, gyro_z_dps, dipole_x_am2, dipole_y_am2, dipole_z_am2, extra) VALUES ");
        let rows: Vec<String> = (0..chunk.len())
            .map(|r| {
                let n: Vec<String> = (1..=13).map(|c| format!("${}", r * 13 + c)).collect();
                format!("({})", n.join(", "))
            })
            .collect();
        q.push_str(&rows.join(", "));
        let mut query = sqlx::query(&q);
        for (i, s) in chunk.iter().enumerate() {
            query = query
                .bind(pass_id)
                .bind((chunk_no * SAMPLES_PER_STATEMENT + i) as i64)
                .bind(format_utc(&s.time));
            for v in s.mag_nt.iter().chain(&s.gyro_dps).chain(&s.dipole_am2) {
                query = query.bind(*v);
            }
            query = query.bind(if s.extra.is_empty() {
                None
            } else {
                Some(serde_json::Value::from(s.extra.clone()).to_string())
            });
        }
        query.execute(&mut **tx).await?;
    }
    Ok(())
}

/// One frame of a raw-frame upload, as stored.
#[derive(Debug, Clone, sqlx::FromRow)]
pub struct FrameRow {
    pub idx: i64,
    pub received_utc: Option<String>,
    pub kind: String,
    pub error: Option<String>,
    /// The decoded fields (JSON text).
    pub decoded: Option<String>,
    pub raw: Vec<u8>,
    /// The frame's time on the housekeeping axis: its reception time, else its on-board time
    /// corrected by the pass's clock offset (not read back with the frame).
    #[sqlx(default)]
    pub time_utc: Option<String>,
}

pub async fn insert_frame(tx: &mut Tx<'_>, pass_id: i64, f: &FrameRow) -> DbResult<()> {
    sqlx::query("INSERT INTO frames (pass_id, idx, received_utc, kind, error, decoded, raw, time_utc) VALUES ($1, $2, $3, $4, $5, $6, $7, $8)")
        .bind(pass_id)
        .bind(f.idx)
        .bind(&f.received_utc)
        .bind(&f.kind)
        .bind(&f.error)
        .bind(&f.decoded)
        .bind(&f.raw)
        .bind(&f.time_utc)
        .execute(&mut **tx)
        .await?;
    Ok(())
}

/// A page of a pass's frames in their order in the upload: `page.after` is the first index
/// of the page (the cursor holds the index after the last one given), `from`/`to` on the
/// reception time.
pub async fn frames(pool: &Pool, pass_id: i64, page: &Page) -> DbResult<Vec<FrameRow>> {
    sqlx::query_as("SELECT idx, received_utc, kind, error, decoded, raw FROM frames WHERE pass_id = $1 AND ($2 IS NULL OR received_utc >= $2) AND ($3 IS NULL OR received_utc < $3) AND ($4 IS NULL OR idx >= $4) ORDER BY idx LIMIT $5")
        .bind(pass_id)
        .bind(&page.from)
        .bind(&page.to)
        .bind(page.after)
        .bind(page.fetch())
        .fetch_all(pool)
        .await
        .map_err(Into::into)
}

/// One reception of a frame: which station heard it, when, and where it said it was.
#[derive(Debug, Clone, serde::Serialize, sqlx::FromRow)]
pub struct ReceptionRow {
    /// The list's cursor: the SiDS reception's id, or a file frame's index + 1.
    #[serde(skip)]
    pub key: i64,
    /// The frame's index in the pass.
    pub frame: i64,
    pub station_id: Option<i64>,
    /// The station's name, where the reception names a known station.
    pub station: Option<String>,
    /// The SiDS `source` (the station's callsign or name as it reported); `null` for a file.
    pub source: Option<String>,
    /// When the station received the frame (its own clock).
    pub received_utc: Option<String>,
    /// Where the station said it was (SiDS), degrees.
    pub latitude: Option<f64>,
    pub longitude: Option<f64>,
    /// When MagOps took the report (SiDS).
    pub reported_at: Option<String>,
}

/// A page of a pass's receptions in order: every SiDS report of each frame (a frame heard by
/// two stations has two), or for a file upload one per frame by the pass's station. `from`/`to`
/// on the reception time.
pub async fn receptions(pool: &Pool, pass_id: i64, page: &Page) -> DbResult<Vec<ReceptionRow>> {
    sqlx::query_as("SELECT * FROM (SELECT r.id AS key, r.frame_idx AS frame, r.station_id, st.name AS station, r.source, r.timestamp AS received_utc, r.latitude, r.longitude, r.received_at AS reported_at FROM sids_receptions r LEFT JOIN stations st ON st.id = r.station_id WHERE r.pass_id = $1 UNION ALL SELECT f.idx + 1 AS key, f.idx AS frame, p.station_id, st.name AS station, NULL AS source, f.received_utc, NULL AS latitude, NULL AS longitude, NULL AS reported_at FROM frames f JOIN passes p ON p.id = f.pass_id LEFT JOIN stations st ON st.id = p.station_id WHERE f.pass_id = $1 AND p.format <> 'sids') x WHERE ($2 IS NULL OR x.received_utc >= $2) AND ($3 IS NULL OR x.received_utc < $3) AND x.key > $4 ORDER BY x.key LIMIT $5")
        .bind(pass_id)
        .bind(&page.from)
        .bind(&page.to)
        .bind(page.after.unwrap_or(0))
        .bind(page.fetch())
        .fetch_all(pool)
        .await
        .map_err(Into::into)
}

/// The upload as received.
#[derive(Debug, Clone, sqlx::FromRow)]
pub struct UploadRow {
    pub content_type: String,
    pub body: Vec<u8>,
    pub sha256: String,
}

pub async fn upload(pool: &Pool, pass_id: i64) -> DbResult<Option<UploadRow>> {
    sqlx::query_as("SELECT content_type, body, sha256 FROM uploads WHERE pass_id = $1")
        .bind(pass_id)
        .fetch_optional(pool)
        .await
        .map_err(Into::into)
}

#[derive(sqlx::FromRow)]
struct TelemetryHead {
    has_gyro: i64,
    has_dipole: i64,
    extra_columns: String,
}

#[derive(sqlx::FromRow)]
struct SampleRow {
    time_utc: String,
    mag_x_nt: Option<f64>,
    mag_y_nt: Option<f64>,
    mag_z_nt: Option<f64>,
    gyro_x_dps: Option<f64>,
    gyro_y_dps: Option<f64>,
    gyro_z_dps: Option<f64>,
    dipole_x_am2: Option<f64>,
    dipole_y_am2: Option<f64>,
    dipole_z_am2: Option<f64>,
    extra: Option<String>,
}

/// The stored samples of a pass, as telemetry; `None` if there is no such pass.
pub async fn telemetry(pool: &Pool, pass_id: i64) -> DbResult<Option<Telemetry>> {
    let Some(head) = sqlx::query_as::<_, TelemetryHead>(
        "SELECT has_gyro, has_dipole, extra_columns FROM passes WHERE id = $1",
    )
    .bind(pass_id)
    .fetch_optional(pool)
    .await?
    else {
        return Ok(None);
    };
    let extra_columns: Vec<String> = serde_json::from_str(&head.extra_columns).unwrap_or_default();
    let rows: Vec<SampleRow> = sqlx::query_as("SELECT time_utc, mag_x_nt, mag_y_nt, mag_z_nt, gyro_x_dps, gyro_y_dps, gyro_z_dps, dipole_x_am2, dipole_y_am2, dipole_z_am2, extra FROM samples WHERE pass_id = $1 ORDER BY idx")
        .bind(pass_id)
        .fetch_all(pool)
        .await?;
    let mut samples = Vec::with_capacity(rows.len());
    for r in rows {
        samples.push(Sample {
            time: parse_utc(&r.time_utc).map_err(|e| sqlx::Error::Decode(Box::new(e)))?,
            mag_nt: [r.mag_x_nt, r.mag_y_nt, r.mag_z_nt],
            gyro_dps: [r.gyro_x_dps, r.gyro_y_dps, r.gyro_z_dps],
            dipole_am2: [r.dipole_x_am2, r.dipole_y_am2, r.dipole_z_am2],
            extra: r
                .extra
                .and_then(|e| serde_json::from_str(&e).ok())
                .unwrap_or_else(|| vec![String::new(); extra_columns.len()]),
        });
    }
    Ok(Some(Telemetry {
        has_gyro: head.has_gyro != 0,
        has_dipole: head.has_dipole != 0,
        extra_columns,
        samples,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::{Mutex, OnceLock};
    use tracing_subscriber::layer::{Context, SubscriberExt};
    use tracing_subscriber::Layer;

    /// The SQL statements sqlx ran while counting (sqlx logs each one as a `sqlx::query` event).
    static STATEMENTS: Mutex<Vec<String>> = Mutex::new(Vec::new());
    static COUNTING: AtomicBool = AtomicBool::new(false);

    struct Statements;
    struct Text(String);
    impl tracing::field::Visit for Text {
        fn record_debug(&mut self, field: &tracing::field::Field, value: &dyn std::fmt::Debug) {
            if field.name() == "db.statement" || field.name() == "summary" {
                self.0.push_str(&format!("{value:?} "));
            }
        }
        fn record_str(&mut self, field: &tracing::field::Field, value: &str) {
            if field.name() == "db.statement" || field.name() == "summary" {
                self.0.push_str(value);
                self.0.push(' ');
            }
        }
    }
    impl<S: tracing::Subscriber> Layer<S> for Statements {
        fn on_event(&self, event: &tracing::Event<'_>, _: Context<'_, S>) {
            if event.metadata().target() == "sqlx::query" && COUNTING.load(Ordering::SeqCst) {
                let mut text = Text(String::new());
                event.record(&mut text);
                STATEMENTS.lock().unwrap().push(text.0);
            }
        }
    }

    fn count_statements() {
        static INSTALLED: OnceLock<()> = OnceLock::new();
        INSTALLED.get_or_init(|| {
            let subscriber = tracing_subscriber::registry().with(Statements);
            tracing::subscriber::set_global_default(subscriber).expect("one global subscriber");
        });
    }

    /// The pass list answered 1 + 3 queries a pass (1 501 for 500 passes); now a page is one
    /// query however many passes there are, quick with 2 000 of them, and the pages by cursor
    /// (with a station filter) visit each pass once, newest first.
    #[tokio::test]
    async fn listing_two_thousand_passes_is_one_query() {
        count_statements();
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
        let (_, tle) = crate::domain::satellites::preset("siriussat-1").unwrap();
        let tle = estimator::orbit::Tle::parse(tle).unwrap();
        let tle = super::super::tles::insert(&mut tx, sat, &tle)
            .await
            .unwrap()
            .unwrap();
        // 2 000 passes; every third has two frames of kind `beacon` and one `error`, every
        // other has two runs (the newest succeeded).
        sqlx::query("WITH RECURSIVE n(i) AS (SELECT 1 UNION ALL SELECT i + 1 FROM n WHERE i < 2000) INSERT INTO passes (id, satellite_id, format, samples, has_gyro, has_dipole, extra_columns, created_at) SELECT i, $1, 'csv', i, 1, 0, '[]', '2026-01-01T00:00:00.000Z' FROM n")
            .bind(sat)
            .execute(&mut *tx)
            .await
            .unwrap();
        sqlx::query("INSERT INTO frames (pass_id, idx, kind, raw) SELECT id, k.idx, k.kind, x'00' FROM passes, (SELECT 0 AS idx, 'beacon' AS kind UNION ALL SELECT 1, 'beacon' UNION ALL SELECT 2, 'error') k WHERE id % 3 = 0")
            .execute(&mut *tx)
            .await
            .unwrap();
        sqlx::query("INSERT INTO runs (pass_id, tle_id, status, params, estimator_version, created_at) SELECT id, $1, s.status, '{}', 'test', '2026-01-01T00:00:00.000Z' FROM passes, (SELECT 1 AS o, 'failed' AS status UNION ALL SELECT 2, 'succeeded') s WHERE id % 2 = 0 ORDER BY id, s.o")
            .bind(tle)
            .execute(&mut *tx)
            .await
            .unwrap();
        tx.commit().await.unwrap();

        STATEMENTS.lock().unwrap().clear();
        COUNTING.store(true, Ordering::SeqCst);
        let t = std::time::Instant::now();
        let page = Page {
            limit: 500,
            after: None,
            from: None,
            to: None,
        };
        let mut list = list(&pool, sat, None, &page).await.unwrap();
        let elapsed = t.elapsed();
        COUNTING.store(false, Ordering::SeqCst);
        let statements: Vec<String> = STATEMENTS
            .lock()
            .unwrap()
            .iter()
            // Other tests migrate their databases meanwhile: their schema scripts are not ours.
            .filter(|s| !s.trim_start().starts_with("--"))
            .filter(|s| s.contains("passes") || s.contains("frames") || s.contains("runs"))
            .cloned()
            .collect();
        assert_eq!(statements.len(), 1, "one query: {statements:#?}");
        assert!(elapsed.as_secs_f64() < 2.0, "{elapsed:?}");

        assert_eq!(list.len(), 501, "a page and one more");
        list.truncate(500);
        assert_eq!(list[0].id, 2000, "newest first");
        let p1998 = &list[2];
        assert_eq!(p1998.id, 1998);
        let kinds: serde_json::Value = serde_json::from_str(&p1998.frame_kinds).unwrap();
        assert_eq!(kinds, serde_json::json!({"beacon": 2, "error": 1}));
        assert_eq!(p1998.latest_run_status, Some(RunStatus::Succeeded));
        let p1999 = &list[1];
        assert_eq!(p1999.frame_kinds, "{}");
        assert_eq!(p1999.latest_run_id, None);

        // Paging by the last id, with the station filter and a time range: every pass of the
        // range once, in order.
        sqlx::query("INSERT INTO stations (id, name, lat_deg, lon_deg, alt_m, min_elevation_deg, created_at) VALUES (7, 'S', 0, 0, 0, 0, '2026-01-01T00:00:00.000Z')")
            .execute(&pool)
            .await
            .unwrap();
        sqlx::query("UPDATE passes SET station_id = 7, start_utc = printf('2026-01-01T00:00:%02d.000Z', id % 60) WHERE id % 5 = 0")
            .execute(&pool)
            .await
            .unwrap();
        let mut page = Page {
            limit: 37,
            after: None,
            from: Some("2026-01-01T00:00:10.000Z".into()),
            to: Some("2026-01-01T00:00:50.000Z".into()),
        };
        let mut seen = Vec::new();
        loop {
            let mut rows = super::list(&pool, sat, Some(7), &page).await.unwrap();
            let more = rows.len() as i64 > page.limit;
            rows.truncate(page.limit as usize);
            seen.extend(rows.iter().map(|r| r.id));
            if !more {
                break;
            }
            page.after = rows.last().map(|r| r.id);
        }
        let expected: Vec<i64> = (1..=2000)
            .rev()
            .filter(|i| i % 5 == 0 && (10..50).contains(&(i % 60)))
            .collect();
        assert_eq!(seen, expected);
    }
}
