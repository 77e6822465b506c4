//! Telemetry uploads: CSV (CONVENTIONS.md), JSON (docs/telemetry-json.md) and SiriusSat raw
//! frames (AX.25 hex lines, KISS, SatNOGS), parsed whole or refused whole, then stored in one
//! transaction with the raw body kept verbatim.
use crate::db::{audit, now, Tx};
use crate::error::{ApiError, ApiResult};
use crate::frames::{decode_frame, split_frames, Decoded, FrameFormat};
use estimator::telemetry::{Sample, Telemetry, MAX_SAMPLES};
use estimator::time::{format_utc, parse_utc};
use serde::Deserialize;
use sha2::{Digest, Sha256};

/// One frame of a raw-frame upload and what became of it.
#[derive(Debug, Clone, serde::Serialize, utoipa::ToSchema)]
pub struct FrameReport {
    pub index: usize,
    /// `extended_beacon` (a sample), `all_zero_sensors`, `beacon` (housekeeping) or `error`.
    pub kind: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub received_utc: Option<String>,
    #[serde(skip)]
    pub decoded: Option<serde_json::Value>,
    #[serde(skip)]
    pub raw: Vec<u8>,
}

/// An upload, parsed.
#[derive(Debug, Clone)]
pub struct Parsed {
    pub format: &'static str,
    pub telemetry: Telemetry,
    pub frames: Vec<FrameReport>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct JsonUpload {
    samples: Vec<JsonSample>,
    #[serde(default)]
    extra_columns: Vec<String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct JsonSample {
    time_utc: String,
    #[serde(rename = "mag_nT")]
    mag_nt: [Option<f64>; 3],
    #[serde(default)]
    gyro_dps: Option<[Option<f64>; 3]>,
    #[serde(default, rename = "dipole_Am2")]
    dipole_am2: Option<[Option<f64>; 3]>,
    #[serde(default)]
    extra: Vec<String>,
}

/// The body as UTF-8 text, or a 400 naming the first bad byte.
pub fn utf8(body: &[u8]) -> ApiResult<&str> {
    std::str::from_utf8(body).map_err(|e| {
        ApiError::bad_request(format!("the body is not UTF-8 at byte {}", e.valid_up_to()))
            .byte(e.valid_up_to())
    })
}

/// Parses the JSON telemetry format.
pub fn parse_json(body: &[u8]) -> ApiResult<Telemetry> {
    if body.iter().find(|b| !b.is_ascii_whitespace()) != Some(&b'{') {
        return Err(ApiError::unprocessable(
            "the body must be a JSON object with `samples` (docs/telemetry-json.md)",
        )
        .field("samples"));
    }
    let upload: JsonUpload = crate::error::from_json(body)?;
    if upload.samples.is_empty() {
        return Err(ApiError::unprocessable("`samples` is empty").field("samples"));
    }
    if upload.samples.len() > MAX_SAMPLES {
        return Err(ApiError::new(
            axum::http::StatusCode::PAYLOAD_TOO_LARGE,
            "Payload too large",
            format!("a pass holds at most {MAX_SAMPLES} samples"),
        ));
    }
    let has_gyro = upload.samples.iter().any(|s| s.gyro_dps.is_some());
    let has_dipole = upload.samples.iter().any(|s| s.dipole_am2.is_some());
    let mut out = Telemetry {
        has_gyro,
        has_dipole,
        extra_columns: upload.extra_columns.clone(),
        samples: Vec::with_capacity(upload.samples.len()),
    };
    for (i, s) in upload.samples.into_iter().enumerate() {
        let at = |field: &str| format!("samples[{i}].{field}");
        let time = parse_utc(&s.time_utc).map_err(|e| {
            ApiError::unprocessable(format!("{}: {e}", at("time_utc"))).field(at("time_utc"))
        })?;
        if let Some(prev) = out.samples.last() {
            if time <= prev.time {
                return Err(ApiError::unprocessable(format!(
                    "{}: {} is not after the previous sample",
                    at("time_utc"),
                    s.time_utc
                ))
                .field(at("time_utc")));
            }
        }
        if s.extra.len() != out.extra_columns.len() {
            return Err(ApiError::unprocessable(format!(
                "{}: {} cells for {} extra_columns",
                at("extra"),
                s.extra.len(),
                out.extra_columns.len()
            ))
            .field(at("extra")));
        }
        out.samples.push(Sample {
            time,
            mag_nt: s.mag_nt,
            gyro_dps: s.gyro_dps.unwrap_or([None; 3]),
            dipole_am2: s.dipole_am2.unwrap_or([None; 3]),
            extra: s.extra,
        });
    }
    Ok(out)
}

/// Splits and decodes raw frames; extended beacons with live sensors become samples (timed by
/// the onboard clock), everything else is reported per frame.
pub fn parse_frames(format: FrameFormat, body: &[u8]) -> ApiResult<(Telemetry, Vec<FrameReport>)> {
    let raw = split_frames(format, body).map_err(|e| {
        let mut err = ApiError::unprocessable(e.to_string());
        if let Some(l) = e.line {
            err = err.row(l);
        }
        if let Some(b) = e.byte {
            err = err.byte(b);
        }
        if let Some(f) = e.frame {
            err = err.frame(f);
        }
        err
    })?;
    let mut reports = Vec::with_capacity(raw.len());
    let mut samples: Vec<(usize, Sample)> = Vec::new();
    for f in raw {
        let received_utc = f.received.as_ref().map(format_utc);
        let (kind, error, decoded) = match decode_frame(&f.bytes) {
            Ok(d) => {
                let json = serde_json::to_value(&d).ok();
                match d {
                    Decoded::ExtendedBeacon {
                        mag_nt,
                        ang_vel_dps,
                        telemetry_time_s,
                        ..
                    } => match chrono::DateTime::from_timestamp(telemetry_time_s, 0) {
                        Some(time) => {
                            samples.push((
                                f.index,
                                Sample {
                                    time,
                                    mag_nt: mag_nt.map(Some),
                                    gyro_dps: ang_vel_dps.map(Some),
                                    dipole_am2: [None; 3],
                                    extra: Vec::new(),
                                },
                            ));
                            ("extended_beacon", None, json)
                        }
                        None => (
                            "error",
                            Some(format!(
                                "onboard time {telemetry_time_s} s is not a valid time"
                            )),
                            json,
                        ),
                    },
                    Decoded::AllZeroSensors { .. } => (
                        "all_zero_sensors",
                        Some(
                            "magnetometer and angular velocity are all zero (sensors not running)"
                                .to_string(),
                        ),
                        json,
                    ),
                    Decoded::Beacon { .. } => ("beacon", None, json),
                }
            }
            Err(e) => ("error", Some(format!("frame {}: {e}", f.index)), None),
        };
        reports.push(FrameReport {
            index: f.index,
            kind: kind.into(),
            error,
            received_utc,
            decoded,
            raw: f.bytes,
        });
    }
    if reports.iter().all(|r| r.kind == "error") {
        let first = reports
            .iter()
            .find_map(|r| r.error.clone())
            .unwrap_or_default();
        return Err(ApiError::unprocessable(format!("no frame decoded; {first}")).frame(0));
    }
    samples.sort_by_key(|(_, s)| s.time);
    let mut telemetry = Telemetry {
        has_gyro: !samples.is_empty(),
        has_dipole: false,
        extra_columns: Vec::new(),
        samples: Vec::with_capacity(samples.len()),
    };
    for (index, s) in samples {
        if telemetry.samples.last().is_some_and(|p| p.time == s.time) {
            if let Some(r) = reports.iter_mut().find(|r| r.index == index) {
                r.kind = "error".into();
                r.error = Some(format!(
                    "frame {index}: onboard time {} repeats an earlier frame's",
                    format_utc(&s.time)
                ));
            }
            continue;
        }
        telemetry.samples.push(s);
    }
    Ok((telemetry, reports))
}

/// Parses an upload by content type and, for raw frames, `format`.
pub fn parse_upload(content_type: &str, format: Option<&str>, body: &[u8]) -> ApiResult<Parsed> {
    let mime = content_type
        .split(';')
        .next()
        .unwrap_or("")
        .trim()
        .to_ascii_lowercase();
    if body.is_empty() {
        return Err(ApiError::bad_request("the body is empty"));
    }
    match mime.as_str() {
        "text/csv" => {
            let text = utf8(body)?;
            Ok(Parsed { format: "csv", telemetry: Telemetry::parse_csv(text)?, frames: Vec::new() })
        }
        "application/json" => Ok(Parsed { format: "json", telemetry: parse_json(body)?, frames: Vec::new() }),
        "application/octet-stream" => {
            let f = format.ok_or_else(|| ApiError::bad_request("raw frames need ?format=ax25-hex|kiss|satnogs").field("format"))?;
            let ff = FrameFormat::parse(f).ok_or_else(|| ApiError::bad_request(format!("unknown format `{f}` (ax25-hex, kiss, satnogs)")).field("format"))?;
            let (telemetry, frames) = parse_frames(ff, body)?;
            let name = match ff {
                FrameFormat::Ax25Hex => "ax25-hex",
                FrameFormat::Kiss => "kiss",
                FrameFormat::Satnogs => "satnogs",
            };
            Ok(Parsed { format: name, telemetry, frames })
        }
        "" => Err(ApiError::unsupported("Content-Type is missing: text/csv, application/json or application/octet-stream")),
        other => Err(ApiError::unsupported(format!("Content-Type `{other}` is not accepted: text/csv, application/json or application/octet-stream"))),
    }
}

/// Stores a parsed upload as a pass, all in the caller's transaction. Returns the pass id.
pub async fn store_pass(
    tx: &mut Tx<'_>,
    satellite_id: i64,
    station_id: Option<i64>,
    user_id: i64,
    content_type: &str,
    body: &[u8],
    parsed: &Parsed,
) -> ApiResult<i64> {
    let t = &parsed.telemetry;
    let start = t.samples.first().map(|s| format_utc(&s.time));
    let end = t.samples.last().map(|s| format_utc(&s.time));
    let extra = serde_json::to_string(&t.extra_columns).map_err(ApiError::internal)?;
    let pass_id: i64 = sqlx::query_scalar(
        "INSERT INTO passes (satellite_id, station_id, format, start_utc, end_utc, samples, has_gyro, has_dipole, extra_columns, created_by, created_at) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?) RETURNING id",
    )
    .bind(satellite_id)
    .bind(station_id)
    .bind(parsed.format)
    .bind(start)
    .bind(end)
    .bind(t.samples.len() as i64)
    .bind(t.has_gyro)
    .bind(t.has_dipole)
    .bind(extra)
    .bind(user_id)
    .bind(now())
    .fetch_one(&mut **tx)
    .await?;
    sqlx::query("INSERT INTO uploads (pass_id, content_type, sha256, body) VALUES (?, ?, ?, ?)")
        .bind(pass_id)
        .bind(content_type)
        .bind(hex::encode(Sha256::digest(body)))
        .bind(body)
        .execute(&mut **tx)
        .await?;
    // Multi-row inserts: 12 values a row, 500 rows a statement, well inside SQLite's limit.
    for (chunk_no, chunk) in t.samples.chunks(500).enumerate() {
        let mut q = String::from("INSERT INTO samples (pass_id, idx, time_utc, mag_x_nt, mag_y_nt, mag_z_nt, gyro_x_dps, gyro_y_dps, gyro_z_dps, dipole_x_am2, dipole_y_am2, dipole_z_am2, extra) VALUES ");
        q.push_str(&vec!["(?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)"; chunk.len()].join(", "));
        let mut query = sqlx::query(&q);
        for (i, s) in chunk.iter().enumerate() {
            query = query
                .bind(pass_id)
                .bind((chunk_no * 500 + i) as i64)
                .bind(format_utc(&s.time));
            for v in s.mag_nt.iter().chain(&s.gyro_dps).chain(&s.dipole_am2) {
                query = query.bind(*v);
            }
            query = query.bind(if s.extra.is_empty() {
                None
            } else {
                serde_json::to_string(&s.extra).ok()
            });
        }
        query.execute(&mut **tx).await?;
    }
    for f in &parsed.frames {
        sqlx::query("INSERT INTO frames (pass_id, idx, received_utc, kind, error, decoded, raw) VALUES (?, ?, ?, ?, ?, ?, ?)")
            .bind(pass_id)
            .bind(f.index as i64)
            .bind(&f.received_utc)
            .bind(&f.kind)
            .bind(&f.error)
            .bind(f.decoded.as_ref().map(|d| d.to_string()))
            .bind(&f.raw)
            .execute(&mut **tx)
            .await?;
    }
    audit(
        tx,
        Some(user_id),
        "pass.upload",
        &format!("pass/{pass_id}"),
        Some(&format!(
            "{} samples, {} frames, {}",
            t.samples.len(),
            parsed.frames.len(),
            parsed.format
        )),
    )
    .await?;
    Ok(pass_id)
}

/// The stored samples of a pass, as telemetry.
pub async fn load_telemetry(pool: &sqlx::SqlitePool, pass_id: i64) -> ApiResult<Telemetry> {
    use sqlx::Row;
    let pass = sqlx::query("SELECT has_gyro, has_dipole, extra_columns FROM passes WHERE id = ?")
        .bind(pass_id)
        .fetch_optional(pool)
        .await?
        .ok_or_else(|| ApiError::not_found(&format!("pass {pass_id}")))?;
    let extra_columns: Vec<String> =
        serde_json::from_str(&pass.try_get::<String, _>("extra_columns")?).unwrap_or_default();
    let rows = sqlx::query("SELECT time_utc, mag_x_nt, mag_y_nt, mag_z_nt, gyro_x_dps, gyro_y_dps, gyro_z_dps, dipole_x_am2, dipole_y_am2, dipole_z_am2, extra FROM samples WHERE pass_id = ? ORDER BY idx").bind(pass_id).fetch_all(pool).await?;
    let mut samples = Vec::with_capacity(rows.len());
    for r in rows {
        let v = |i: usize| -> ApiResult<Option<f64>> { Ok(r.try_get(i)?) };
        let time: String = r.try_get(0)?;
        let extra: Option<String> = r.try_get(10)?;
        samples.push(Sample {
            time: parse_utc(&time).map_err(ApiError::internal)?,
            mag_nt: [v(1)?, v(2)?, v(3)?],
            gyro_dps: [v(4)?, v(5)?, v(6)?],
            dipole_am2: [v(7)?, v(8)?, v(9)?],
            extra: extra
                .and_then(|e| serde_json::from_str(&e).ok())
                .unwrap_or_else(|| vec![String::new(); extra_columns.len()]),
        });
    }
    Ok(Telemetry {
        has_gyro: pass.try_get("has_gyro")?,
        has_dipole: pass.try_get("has_dipole")?,
        extra_columns,
        samples,
    })
}
