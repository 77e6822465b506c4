//! The pass telemetry of `CONVENTIONS.md` (CSV): parsing with errors that name the row and
//! column, and writing. Text in, text out: no files are touched here.
use crate::error::{Error, Result};
use crate::time::{format_utc, parse_utc, Epoch};
use std::borrow::Cow;

/// One telemetry sample. An empty cell is `None` for that sample and sensor.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    pub time: Epoch,
    /// Magnetometer reading in body axes [nT].
    pub mag_nt: [Option<f64>; 3],
    /// Angular velocity sensor reading in body axes [deg/s].
    pub gyro_dps: [Option<f64>; 3],
    /// Dipole the magnetorquers applied from this sample to the next [A·m²].
    pub dipole_am2: [Option<f64>; 3],
    /// Cells of the unknown columns, in the order of [`Telemetry::extra_columns`].
    pub extra: Vec<String>,
}

/// A pass: samples in strictly increasing time.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Telemetry {
    pub has_gyro: bool,
    pub has_dipole: bool,
    pub extra_columns: Vec<String>,
    pub samples: Vec<Sample>,
}

const MAG: [&str; 3] = ["mag_x_nT", "mag_y_nT", "mag_z_nT"];
const GYRO: [&str; 3] = ["gyro_x_dps", "gyro_y_dps", "gyro_z_dps"];
const DIPOLE: [&str; 3] = ["dipole_x_Am2", "dipole_y_Am2", "dipole_z_Am2"];

/// Most samples a pass may hold (a day at 1 Hz is 86 400).
pub const MAX_SAMPLES: usize = 200_000;
/// Most columns a CSV may have (the 10 known ones and room for a beacon's housekeeping).
pub const MAX_COLUMNS: usize = 64;
/// Largest field component a magnetometer in orbit can read [nT]: the geomagnetic field is
/// below 70 000 nT even at the surface, so anything past this is a broken reading.
pub const MAX_FIELD_NT: f64 = 200_000.0;
/// Largest angular rate component a reading may have [deg/s] (a turn per second).
pub const MAX_RATE_DPS: f64 = 360.0;
/// Largest dipole component a 1U–6U magnetorquer gives [A·m²].
pub const MAX_DIPOLE_AM2: f64 = 10.0;

/// Per quantity (field, rate, dipole): its CSV columns, the largest magnitude a component may
/// have, and its unit.
const BOUNDS: [([&str; 3], f64, &str); 3] = [
    (MAG, MAX_FIELD_NT, "nT"),
    (GYRO, MAX_RATE_DPS, "deg/s"),
    (DIPOLE, MAX_DIPOLE_AM2, "A·m²"),
];

fn group(header: &[String], names: [&str; 3], required: bool) -> Result<Option<[usize; 3]>> {
    let idx: Vec<Option<usize>> = names
        .iter()
        .map(|n| header.iter().position(|h| h == n))
        .collect();
    if idx.iter().all(Option::is_some) {
        return Ok(Some([idx[0].unwrap(), idx[1].unwrap(), idx[2].unwrap()]));
    }
    let missing = names
        .iter()
        .zip(&idx)
        .find(|(_, i)| i.is_none())
        .map(|(n, _)| *n)
        .unwrap_or_default();
    if required || idx.iter().any(Option::is_some) {
        // Point at a column that looks like the same quantity in another unit.
        let stem = &missing[..missing.rfind('_').unwrap_or(missing.len())];
        let hint = header
            .iter()
            .find(|h| h.starts_with(stem) && h.as_str() != missing)
            .map(|h| format!(" (found `{h}`: the unit must be the one in `{missing}`)"))
            .unwrap_or_default();
        return Err(Error::BadTelemetry {
            row: 1,
            column: missing.to_string(),
            reason: format!("required column is missing{hint}"),
        });
    }
    Ok(None)
}

fn cell(row: usize, column: &str, text: &str) -> Result<Option<f64>> {
    let t = text.trim();
    if t.is_empty() {
        return Ok(None);
    }
    match t.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(Some(v)),
        Ok(_) => Err(Error::BadTelemetry {
            row,
            column: column.into(),
            reason: format!("`{t}` is not a finite number"),
        }),
        Err(_) => Err(Error::BadTelemetry {
            row,
            column: column.into(),
            reason: format!("`{t}` is not a number"),
        }),
    }
}

/// The header's own errors (row 1): more than [`MAX_COLUMNS`] columns, a repeated column, no
/// `time_utc`; the position of `time_utc` where it is sound.
fn check_header(header: &[String]) -> Result<usize> {
    if header.len() > MAX_COLUMNS {
        return Err(Error::BadTelemetry {
            row: 1,
            column: header[MAX_COLUMNS].clone(),
            reason: format!(
                "the header has {} columns; at most {MAX_COLUMNS}",
                header.len()
            ),
        });
    }
    let mut seen = std::collections::HashSet::with_capacity(header.len());
    if let Some((i, h)) = header
        .iter()
        .enumerate()
        .find(|(_, h)| !seen.insert(h.as_str()))
    {
        return Err(Error::BadTelemetry {
            row: 1,
            column: h.clone(),
            reason: format!("column {} repeats an earlier column", i + 1),
        });
    }
    let time_col =
        header
            .iter()
            .position(|h| h == "time_utc")
            .ok_or_else(|| Error::BadTelemetry {
                row: 1,
                column: "time_utc".into(),
                reason: "required column is missing".into(),
            })?;
    Ok(time_col)
}

impl Telemetry {
    /// Parses the CSV of `CONVENTIONS.md`. Rows are numbered as in a text editor (header = 1).
    /// Columns may come in any order; unknown columns are kept.
    pub fn parse_csv(text: &str) -> Result<Self> {
        let mut reader = csv::ReaderBuilder::new()
            .has_headers(true)
            .flexible(true)
            .trim(csv::Trim::All)
            .from_reader(text.as_bytes());
        let header: Vec<String> = reader
            .headers()
            .map_err(|e| Error::BadTelemetry {
                row: 1,
                column: String::new(),
                reason: e.to_string(),
            })?
            .iter()
            .map(|h| h.trim_start_matches('\u{feff}').to_string())
            .collect();
        let time_col = check_header(&header)?;
        let mag = group(&header, MAG, true)?.expect("required");
        let gyro = group(&header, GYRO, false)?;
        let dipole = group(&header, DIPOLE, false)?;
        let known: Vec<usize> = [time_col]
            .into_iter()
            .chain(mag)
            .chain(gyro.into_iter().flatten())
            .chain(dipole.into_iter().flatten())
            .collect();
        let extra_idx: Vec<usize> = (0..header.len()).filter(|i| !known.contains(i)).collect();
        let mut out = Telemetry {
            has_gyro: gyro.is_some(),
            has_dipole: dipole.is_some(),
            extra_columns: extra_idx.iter().map(|&i| header[i].clone()).collect(),
            samples: Vec::new(),
        };
        for (k, record) in reader.records().enumerate() {
            let row = k + 2;
            let record = record.map_err(|e| Error::BadTelemetry {
                row,
                column: String::new(),
                reason: e.to_string(),
            })?;
            if record.len() != header.len() {
                return Err(Error::BadTelemetry {
                    row,
                    column: String::new(),
                    reason: format!(
                        "has {} cells, the header has {}",
                        record.len(),
                        header.len()
                    ),
                });
            }
            if out.samples.len() >= MAX_SAMPLES {
                return Err(Error::BadTelemetry {
                    row,
                    column: String::new(),
                    reason: format!("a pass holds at most {MAX_SAMPLES} samples"),
                });
            }
            let time = parse_utc(&record[time_col]).map_err(|e| Error::BadTelemetry {
                row,
                column: "time_utc".into(),
                reason: e.to_string(),
            })?;
            if let Some(prev) = out.samples.last() {
                if time <= prev.time {
                    return Err(Error::BadTelemetry {
                        row,
                        column: "time_utc".into(),
                        reason: format!(
                            "{} is not after the previous row's {}",
                            format_utc(&time),
                            format_utc(&prev.time)
                        ),
                    });
                }
            }
            let read = |cols: Option<[usize; 3]>, names: [&str; 3]| -> Result<[Option<f64>; 3]> {
                let mut v = [None; 3];
                if let Some(c) = cols {
                    for a in 0..3 {
                        v[a] = cell(row, names[a], &record[c[a]])?;
                    }
                }
                Ok(v)
            };
            out.samples.push(Sample {
                time,
                mag_nt: read(Some(mag), MAG)?,
                gyro_dps: read(gyro, GYRO)?,
                dipole_am2: read(dipole, DIPOLE)?,
                extra: extra_idx.iter().map(|&i| record[i].to_string()).collect(),
            });
        }
        if out.samples.is_empty() {
            return Err(Error::BadTelemetry {
                row: 2,
                column: String::new(),
                reason: "no data rows".into(),
            });
        }
        if let Some((i, column, reason)) = out.first_unphysical() {
            return Err(Error::BadTelemetry {
                row: i + 2,
                column: column.into(),
                reason,
            });
        }
        Ok(out)
    }

    /// The first reading no sensor gives ([`MAX_FIELD_NT`], [`MAX_RATE_DPS`],
    /// [`MAX_DIPOLE_AM2`] per component): (sample index, CSV column, reason).
    pub fn first_unphysical(&self) -> Option<(usize, &'static str, String)> {
        self.samples.iter().enumerate().find_map(|(i, s)| {
            [s.mag_nt, s.gyro_dps, s.dipole_am2]
                .iter()
                .zip(BOUNDS)
                .find_map(|(values, (names, bound, unit))| {
                    let a = (0..3).find(|&a| values[a].is_some_and(|v| v.abs() > bound))?;
                    let v = values[a]?;
                    Some((
                        i,
                        names[a],
                        format!("{v} {unit} is beyond ±{bound} {unit}, which no sensor reads"),
                    ))
                })
        })
    }

    /// The time from the first sample to the last [s] (0 for fewer than two).
    pub fn span_s(&self) -> f64 {
        match (self.samples.first(), self.samples.last()) {
            (Some(a), Some(b)) => (b.time - a.time).num_milliseconds() as f64 / 1e3,
            _ => 0.0,
        }
    }

    /// Writes the CSV: field to 0.001 nT, rates to 1e-6 deg/s, dipoles exactly. The extra columns'
    /// names and cells are written [`spreadsheet_safe`], so a cell uploaded as `=HYPERLINK(…)`
    /// comes back as `'=HYPERLINK(…)` (text, not a formula, in a spreadsheet); numbers are
    /// written as they are.
    pub fn to_csv(&self) -> String {
        let mut header: Vec<Cow<'_, str>> = vec!["time_utc".into()];
        header.extend(MAG.map(Cow::from));
        if self.has_gyro {
            header.extend(GYRO.map(Cow::from));
        }
        if self.has_dipole {
            header.extend(DIPOLE.map(Cow::from));
        }
        header.extend(self.extra_columns.iter().map(|c| spreadsheet_safe(c)));
        // RFC 4180 quoting through the csv crate, so that a cell with a comma, a quote or a
        // line break (an extra column as uploaded) stays one cell.
        let mut w = csv::WriterBuilder::new()
            .terminator(csv::Terminator::Any(b'\n'))
            .from_writer(Vec::new());
        let fmt = |v: &Option<f64>, decimals: Option<usize>| match (v, decimals) {
            (None, _) => String::new(),
            (Some(x), Some(d)) => format!("{x:.d$}"),
            (Some(x), None) => format!("{x}"),
        };
        // Writing to a Vec cannot fail.
        w.write_record(header.iter().map(|h| h.as_bytes()))
            .expect("in-memory CSV");
        for s in &self.samples {
            let mut cells = vec![format_utc(&s.time)];
            cells.extend(s.mag_nt.iter().map(|v| fmt(v, Some(3))));
            if self.has_gyro {
                cells.extend(s.gyro_dps.iter().map(|v| fmt(v, Some(6))));
            }
            if self.has_dipole {
                cells.extend(s.dipole_am2.iter().map(|v| fmt(v, None)));
            }
            cells.extend(s.extra.iter().map(|c| spreadsheet_safe(c).into_owned()));
            w.write_record(&cells).expect("in-memory CSV");
        }
        let bytes = w.into_inner().expect("in-memory CSV");
        String::from_utf8(bytes).expect("the cells are UTF-8 strings")
    }
}

/// A CSV cell that a spreadsheet will not run as a formula (OWASP, *CSV Injection*): a cell
/// beginning with `=`, `+`, `-`, `@`, a tab or a carriage return gets a leading `'`, unless it
/// is a plain decimal number (`-12.5`, `+3e-4`: a negative reading is not a formula, and stays
/// a number). Everything else is returned as it is.
pub fn spreadsheet_safe(cell: &str) -> Cow<'_, str> {
    let starts_like_formula = cell
        .chars()
        .next()
        .is_some_and(|c| matches!(c, '=' | '+' | '-' | '@' | '\t' | '\r'));
    if starts_like_formula && !is_plain_number(cell) {
        Cow::Owned(format!("'{cell}"))
    } else {
        Cow::Borrowed(cell)
    }
}

/// `[+-]digits[.digits][(e|E)[+-]digits]` (or `[+-].digits…`): what every spreadsheet reads as
/// a number. Not `inf` or `NaN`, which Rust would parse but a spreadsheet reads as a name.
fn is_plain_number(s: &str) -> bool {
    let b = s.as_bytes();
    let mut i = usize::from(matches!(b.first(), Some(b'+' | b'-')));
    let digits = |i: &mut usize| {
        let start = *i;
        while *i < b.len() && b[*i].is_ascii_digit() {
            *i += 1;
        }
        *i - start
    };
    let mut mantissa = digits(&mut i);
    if i < b.len() && b[i] == b'.' {
        i += 1;
        mantissa += digits(&mut i);
    }
    if mantissa == 0 {
        return false;
    }
    if i < b.len() && matches!(b[i], b'e' | b'E') {
        i += 1;
        if i < b.len() && matches!(b[i], b'+' | b'-') {
            i += 1;
        }
        if digits(&mut i) == 0 {
            return false;
        }
    }
    i == b.len()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// F11 of the security review: formula cells and header names of extra columns come back
    /// neutralised; negative numbers stay numbers. Fails on the writer that echoed them.
    #[test]
    fn formula_cells_and_headers_are_neutralised_and_numbers_kept() {
        let csv = "time_utc,mag_x_nT,mag_y_nT,mag_z_nT,\"=HYPERLINK(\"\"http://evil.example/\"\";\"\"x\"\")\",b,c,d,e,f,g\n\
                   2019-08-06T10:00:00.000Z,-12.5,2,3,=cmd|' /C calc'!A0,@SUM(1+1),-3.25,+7,\"\tx\",-inf,plain\n";
        let mut t = Telemetry::parse_csv(csv).unwrap();
        // The parser trims cells; a tab-led cell can still be made in code.
        t.samples[0].extra[4] = "\tx".into();
        let out = t.to_csv();
        assert!(out.contains(",'\tx,"), "{out}");
        let back = Telemetry::parse_csv(&out).unwrap();
        assert_eq!(
            back.extra_columns[0],
            "'=HYPERLINK(\"http://evil.example/\";\"x\")"
        );
        assert_eq!(
            back.samples[0].extra,
            [
                "'=cmd|' /C calc'!A0",
                "'@SUM(1+1)",
                "-3.25",
                "+7",
                "'\tx",
                "'-inf",
                "plain"
            ]
        );
        assert_eq!(back.samples[0].mag_nt[0], Some(-12.5));
        assert!(out.contains(",-12.500,"), "{out}");
        for (cell, safe) in [
            ("-12.5", "-12.5"),
            ("-.5e-3", "-.5e-3"),
            ("+1E5", "+1E5"),
            ("-", "'-"),
            ("-1+2", "'-1+2"),
            ("1e", "1e"),
            ("-1e", "'-1e"),
            ("\rA", "'\rA"),
            ("=1", "'=1"),
            ("'=1", "'=1"),
            ("", ""),
        ] {
            assert_eq!(spreadsheet_safe(cell), safe, "{cell:?}");
        }
    }

    #[test]
    fn an_extra_cell_with_a_comma_stays_one_cell_through_to_csv() {
        let csv = "time_utc,mag_x_nT,mag_y_nT,mag_z_nT,note\n2019-08-06T10:00:00.000Z,1,2,3,\"a, b \"\"c\"\"\"\n";
        let t = Telemetry::parse_csv(csv).unwrap();
        assert_eq!(t.samples[0].extra, vec!["a, b \"c\"".to_string()]);
        let again = Telemetry::parse_csv(&t.to_csv()).unwrap();
        assert_eq!(again.extra_columns, vec!["note".to_string()]);
        assert_eq!(again.samples[0].extra, t.samples[0].extra);
    }

    #[test]
    fn parses_any_order_missing_cells_and_extra_columns() {
        let csv = "mag_z_nT,time_utc,mag_x_nT,mag_y_nT,temp_C\n3,2019-08-06T10:00:00.000Z,1,2,20\n,2019-08-06T10:00:01Z,1.5,2.5,21\n";
        let t = Telemetry::parse_csv(csv).unwrap();
        assert_eq!(t.samples.len(), 2);
        assert_eq!(t.samples[0].mag_nt, [Some(1.0), Some(2.0), Some(3.0)]);
        assert_eq!(t.samples[1].mag_nt[2], None);
        assert!(!t.has_gyro && t.extra_columns == ["temp_C"]);
        let back = Telemetry::parse_csv(&t.to_csv()).unwrap();
        assert_eq!(back, t);
    }

    #[test]
    fn errors_name_row_and_column() {
        let e = |s: &str| match Telemetry::parse_csv(s) {
            Err(Error::BadTelemetry { row, column, .. }) => (row, column),
            other => panic!("{other:?}"),
        };
        let h = "time_utc,mag_x_nT,mag_y_nT,mag_z_nT\n";
        assert_eq!(
            e(&format!("{h}2019-08-06T10:00:00Z,1,NaN,3\n")),
            (2, "mag_y_nT".into())
        );
        assert_eq!(
            e(&format!(
                "{h}2019-08-06T10:00:00Z,1,2,3\n2019-08-06T10:00:00Z,1,2,3\n"
            )),
            (3, "time_utc".into())
        );
        assert_eq!(
            e(&format!("{h}2019-08-06T10:00:00Z,1,2,x\n")),
            (2, "mag_z_nT".into())
        );
        assert_eq!(
            e("time_utc,mag_x_uT,mag_y_uT,mag_z_uT\n2019-08-06T10:00:00Z,1,2,3\n"),
            (1, "mag_x_nT".into())
        );
        assert_eq!(
            e(&format!("{h}2019-08-06T10:00:00Z,1,2\n")),
            (2, String::new())
        );
        assert_eq!(
            e("time_utc,mag_x_nT,mag_y_nT,mag_z_nT,gyro_x_dps\n2019-08-06T10:00:00Z,1,2,3,4\n"),
            (1, "gyro_y_dps".into())
        );
        assert_eq!(e(h), (2, String::new()));
    }
}
