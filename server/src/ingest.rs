//! Telemetry uploads: CSV (CONVENTIONS.md), JSON (docs/telemetry-json.md) and SiriusSat raw
//! frames (AX.25 hex lines, KISS, SatNOGS), parsed whole or refused whole, then stored in one
//! transaction with the raw body kept verbatim.
use crate::beacons::{decode_frame, Decoded};
use crate::domain::clock::{self, ClockOffset};
use crate::domain::{RuleError, RuleResult};
use crate::radio::containers::{split_frames, FrameFormat};
use estimator::telemetry::{Sample, Telemetry, MAX_SAMPLES};
use estimator::time::{format_utc, parse_utc};
use serde::Deserialize;

/// One frame of a raw-frame upload and what became of it.
#[derive(Debug, Clone, serde::Serialize)]
pub struct FrameReport {
    pub index: usize,
    /// `extended_beacon` (a sample), `all_zero_sensors`, `beacon` (housekeeping) or `error`.
    pub kind: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub received_utc: Option<String>,
    /// The on-board time the frame carries (an extended beacon's `telemetry_time_s`, a
    /// housekeeping beacon's `uhf_time_s`), uncorrected.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub onboard_utc: Option<String>,
    #[serde(skip)]
    pub decoded: Option<serde_json::Value>,
    #[serde(skip)]
    pub raw: Vec<u8>,
}

/// An upload, parsed.
#[derive(Debug, Clone)]
pub struct Parsed {
    pub format: &'static str,
    /// The validated media type, without parameters: what is stored, never the client's header.
    pub media_type: &'static str,
    pub telemetry: Telemetry,
    pub frames: Vec<FrameReport>,
    /// The on-board clock's offset, for raw frames with reception times (the samples' times
    /// are corrected by it already).
    pub clock: Option<ClockOffset>,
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
pub fn utf8(body: &[u8]) -> RuleResult<&str> {
    std::str::from_utf8(body).map_err(|e| {
        RuleError::malformed(format!("the body is not UTF-8 at byte {}", e.valid_up_to()))
            .byte(e.valid_up_to())
    })
}

/// Parses the JSON telemetry format.
pub fn parse_json(body: &[u8]) -> RuleResult<Telemetry> {
    if body.iter().find(|b| !b.is_ascii_whitespace()) != Some(&b'{') {
        return Err(RuleError::invalid(
            "the body must be a JSON object with `samples` (docs/telemetry-json.md)",
        )
        .field("samples"));
    }
    let upload: JsonUpload = crate::domain::from_json(body)?;
    if upload.samples.is_empty() {
        return Err(RuleError::invalid("`samples` is empty").field("samples"));
    }
    if upload.samples.len() > MAX_SAMPLES {
        return Err(RuleError::invalid(format!(
            "{} samples: a pass holds at most {MAX_SAMPLES}",
            upload.samples.len()
        ))
        .field("samples"));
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
            RuleError::invalid(format!("{}: {e}", at("time_utc"))).field(at("time_utc"))
        })?;
        if let Some(prev) = out.samples.last() {
            if time <= prev.time {
                return Err(RuleError::invalid(format!(
                    "{}: {} is not after the previous sample",
                    at("time_utc"),
                    s.time_utc
                ))
                .field(at("time_utc")));
            }
        }
        if s.extra.len() != out.extra_columns.len() {
            return Err(RuleError::invalid(format!(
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

/// The on-board time a decoded frame carries [Unix s]: an extended beacon's
/// `telemetry_time_s` (when its sample was taken), a housekeeping beacon's `uhf_time_s` (the
/// transmitter's own stamp; `pss_time_s` is the power system's, 1 s earlier). An all-zero
/// extended beacon's time is zero with the rest: none.
fn onboard_time_s(d: &Decoded) -> Option<i64> {
    match d {
        Decoded::ExtendedBeacon {
            telemetry_time_s, ..
        } => Some(*telemetry_time_s),
        Decoded::Beacon { fields, .. } => fields.get("uhf_time_s").and_then(|v| v.as_i64()),
        Decoded::AllZeroSensors { .. } => None,
    }
}

/// A container that does not split (a bad KISS escape, a hex line that is not hex) as a rule
/// error locating it by line, byte and frame.
fn container_error(e: crate::radio::containers::UploadError) -> RuleError {
    let mut err = RuleError::invalid(e.to_string());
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
}

/// Splits and decodes raw frames; extended beacons with live sensors become samples, everything
/// else is reported per frame. The samples are timed by the on-board clock, corrected by its
/// offset where frames carry a reception time too ([`clock::estimate`] over every frame with
/// both times, housekeeping beacons included), which is returned; without reception times they
/// keep the on-board time and there is no offset.
pub fn parse_frames(
    format: FrameFormat,
    body: &[u8],
) -> RuleResult<(Telemetry, Vec<FrameReport>, Option<ClockOffset>)> {
    let raw = split_frames(format, body).map_err(container_error)?;
    let mut reports = Vec::with_capacity(raw.len());
    let mut samples: Vec<(usize, Sample)> = Vec::new();
    // (reception − on-board) [s] of each frame with both.
    let mut differences = Vec::new();
    for f in raw {
        let received_utc = f.received.as_ref().map(format_utc);
        let mut onboard_utc = None;
        let (kind, error, decoded) = match decode_frame(&f.bytes) {
            Ok(d) => {
                let json = serde_json::to_value(&d).ok();
                let onboard =
                    onboard_time_s(&d).and_then(|t| chrono::DateTime::from_timestamp(t, 0));
                if let Some(on) = onboard {
                    onboard_utc = Some(format_utc(&on));
                    if let Some(rx) = f.received {
                        differences.push(estimator::time::seconds_between(&on, &rx));
                    }
                }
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
            onboard_utc,
            decoded,
            raw: f.bytes,
        });
    }
    if reports.iter().all(|r| r.kind == "error") {
        let first = reports
            .iter()
            .find_map(|r| r.error.clone())
            .unwrap_or_default();
        return Err(RuleError::invalid(format!("no frame decoded; {first}")).frame(0));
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
    let offset = clock::estimate(&differences);
    if let Some(c) = &offset {
        let shift = chrono::Duration::milliseconds((c.offset_s * 1e3).round() as i64);
        for s in &mut telemetry.samples {
            s.time += shift;
        }
    }
    Ok((telemetry, reports, offset))
}

/// Sparsest a pass may be on average [s per sample]: with it, the run's tables and
/// propagation (which follow the span) stay bounded by the number of samples uploaded.
pub const MAX_MEAN_INTERVAL_S: f64 = 300.0;

/// Refuses (422, naming the limit and where it is passed) a pass whose samples span more than
/// `max_span_s` (the run's work and memory grow with the span, not only with the samples), that
/// holds more than [`MAX_SAMPLES`] samples, whose samples are sparser than
/// [`MAX_MEAN_INTERVAL_S`] on average, or that has a reading no sensor can give.
pub fn check_limits(parsed: &Parsed, max_span_s: f64) -> RuleResult<()> {
    let t = &parsed.telemetry;
    let csv = parsed.format == "csv";
    let at = |i: usize, column: &str| {
        if csv {
            format!("row {}, column {column}", i + 2)
        } else {
            format!("samples[{i}] ({column})")
        }
    };
    if t.samples.len() > MAX_SAMPLES {
        return Err(RuleError::invalid(format!(
            "{} samples: a pass holds at most {MAX_SAMPLES}",
            t.samples.len()
        ))
        .field("samples"));
    }
    if let Some((i, column, reason)) = t.first_unphysical() {
        let e = RuleError::invalid(format!("{}: {reason}", at(i, column))).field(column);
        return Err(if csv { e.row(i + 2) } else { e.frame(i) });
    }
    let span = t.span_s();
    let mean_interval = span / t.samples.len().max(1) as f64;
    if mean_interval > MAX_MEAN_INTERVAL_S {
        return Err(RuleError::invalid(format!(
            "{} samples over {span:.0} s: one every {mean_interval:.0} s on average, sparser than one every {MAX_MEAN_INTERVAL_S} s; a run's work follows the span, so upload each pass on its own",
            t.samples.len()
        ))
        .field("time_utc"));
    }
    if span > max_span_s {
        let last = t.samples.len() - 1;
        let e = RuleError::invalid(format!(
            "the samples span {:.0} s ({:.1} h): a pass may span at most {:.0} s ({:.1} h); {} is past it",
            span,
            span / 3600.0,
            max_span_s,
            max_span_s / 3600.0,
            at(last, "time_utc")
        ))
        .field("time_utc");
        return Err(if csv { e.row(last + 2) } else { e });
    }
    Ok(())
}

/// Parses an upload by content type and, for raw frames, `format`.
pub fn parse_upload(content_type: &str, format: Option<&str>, body: &[u8]) -> RuleResult<Parsed> {
    let mime = content_type
        .split(';')
        .next()
        .unwrap_or("")
        .trim()
        .to_ascii_lowercase();
    if body.is_empty() {
        return Err(RuleError::malformed("the body is empty"));
    }
    match mime.as_str() {
        "text/csv" => {
            let text = utf8(body)?;
            Ok(Parsed { format: "csv", media_type: "text/csv", telemetry: Telemetry::parse_csv(text)?, frames: Vec::new(), clock: None })
        }
        "application/json" => Ok(Parsed { format: "json", media_type: "application/json", telemetry: parse_json(body)?, frames: Vec::new(), clock: None }),
        "application/octet-stream" => {
            let f = format.ok_or_else(|| RuleError::malformed("raw frames need ?format=ax25-hex|kiss|satnogs").field("format"))?;
            let ff = FrameFormat::parse(f).ok_or_else(|| RuleError::malformed(format!("unknown format `{f}` (ax25-hex, kiss, satnogs)")).field("format"))?;
            let (telemetry, frames, clock) = parse_frames(ff, body)?;
            Ok(Parsed { format: ff.as_str(), media_type: "application/octet-stream", telemetry, frames, clock })
        }
        "" => Err(RuleError::unsupported("Content-Type is missing: text/csv, application/json or application/octet-stream")),
        other => Err(RuleError::unsupported(format!("Content-Type `{other}` is not accepted: text/csv, application/json or application/octet-stream"))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::beacons::encode_extended_beacon;

    fn at(s: &str) -> chrono::DateTime<chrono::Utc> {
        parse_utc(s).unwrap()
    }

    /// An ax25-hex line of an extended beacon taken at on-board time `onboard_s`, received at
    /// `received` if given.
    fn line(onboard_s: i64, received: Option<chrono::DateTime<chrono::Utc>>) -> String {
        let frame = encode_extended_beacon(
            "RS13S-1",
            "R2ANF",
            [20000.0, 1000.0, -30000.0],
            [2.0, -3.0, 4.0],
            onboard_s as i32,
        );
        match received {
            Some(t) => format!("{} {}\n", format_utc(&t), hex::encode(frame)),
            None => format!("{}\n", hex::encode(frame)),
        }
    }

    #[test]
    fn samples_are_timed_by_the_onboard_clock_plus_the_median_offset() {
        // A clock 76 days slow; frames received 0.2, 1.2 or 2.2 s after their on-board second.
        let t0 = at("2018-08-22T13:48:22Z");
        let lag = 76 * 86_400;
        let body: String = (0..12)
            .map(|k| {
                let onboard = t0.timestamp() - lag + 10 * k;
                let latency = chrono::Duration::milliseconds(200 + 1000 * (k % 3));
                let rx = chrono::DateTime::from_timestamp(onboard + lag, 0).unwrap() + latency;
                line(onboard, Some(rx))
            })
            .collect();
        let (t, reports, c) = parse_frames(FrameFormat::Ax25Hex, body.as_bytes()).unwrap();
        let c = c.expect("reception times give an offset");
        // Four frames each at lag + 0.2, 1.2, 2.2 s: the median is the middle one.
        assert_eq!(c.frames, 12);
        assert!((c.offset_s - (lag as f64 + 1.2)).abs() < 1e-9, "{c:?}");
        assert!((c.spread_s - 1.0).abs() < 1e-9, "{c:?}");
        assert!(c.is_constant());
        assert_eq!(t.samples.len(), 12);
        for (k, s) in t.samples.iter().enumerate() {
            let onboard = t0.timestamp() - lag + 10 * k as i64;
            assert_eq!(
                s.time,
                chrono::DateTime::from_timestamp(onboard + lag, 200_000_000).unwrap()
                    + chrono::Duration::seconds(1),
                "sample {k}"
            );
        }
        // Each frame reports its uncorrected on-board time beside its reception.
        assert_eq!(
            reports[0].onboard_utc.as_deref(),
            Some("2018-06-07T13:48:22.000Z")
        );
        assert_eq!(
            reports[0].received_utc.as_deref(),
            Some("2018-08-22T13:48:22.200Z")
        );
    }

    #[test]
    fn without_reception_times_the_onboard_time_stays() {
        let body: String = (0..5).map(|k| line(1_528_367_676 + k, None)).collect();
        let (t, _, c) = parse_frames(FrameFormat::Ax25Hex, body.as_bytes()).unwrap();
        assert_eq!(c, None);
        assert_eq!(t.samples[0].time, at("2018-06-07T10:34:36Z"));
        // Frames with and without reception times in one upload: all corrected by the offset
        // of those that have one.
        let body = format!(
            "{}{}",
            line(1_528_367_676, Some(at("2018-08-22T13:48:22Z"))),
            line(1_528_367_686, None)
        );
        let (t, _, c) = parse_frames(FrameFormat::Ax25Hex, body.as_bytes()).unwrap();
        assert_eq!(c.map(|c| (c.offset_s, c.frames)), Some((6_578_026.0, 1)));
        assert_eq!(t.samples[1].time, at("2018-08-22T13:48:32Z"));
    }

    /// The real frames of SatNOGS observation 219992, received when their files are named: the
    /// three housekeeping beacons carry the on-board time (`uhf_time_s`), the three all-zero
    /// extended beacons none.
    #[test]
    fn the_real_beacons_give_the_offset_of_the_2018_clock() {
        let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../tests/data/satnogs-219992");
        let body: String = [
            "13-46-52", "13-47-22", "13-48-22", "13-48-52", "13-49-22", "13-50-22",
        ]
        .iter()
        .map(|stamp| {
            let bytes = std::fs::read(format!("{dir}/data_219992_2018-08-22T{stamp}")).unwrap();
            format!(
                "2018-08-22T{}Z {}\n",
                stamp.replace('-', ":"),
                hex::encode(bytes)
            )
        })
        .collect();
        let (t, reports, c) = parse_frames(FrameFormat::Ax25Hex, body.as_bytes()).unwrap();
        let c = c.unwrap();
        // 2018-08-22T13:48:22Z is 1534945702 s; its beacon's uhf_time_s is 1528367676.
        assert_eq!((c.offset_s, c.spread_s, c.frames), (6_578_026.0, 0.0, 3));
        assert!(t.samples.is_empty());
        let onboard: Vec<Option<&str>> = reports.iter().map(|r| r.onboard_utc.as_deref()).collect();
        assert_eq!(onboard[0], None, "an all-zero extended beacon has no time");
        assert_eq!(onboard[2], Some("2018-06-07T10:34:36.000Z"));
    }
}
