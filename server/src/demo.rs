//! The embedded default: on an empty database, SiriusSat-1 (preset), a ground station, one
//! simulated pass with its run queued, and an admin user whose token goes to a file only its owner can read.
use crate::db::Pool;
use crate::db::{self, Role};
use crate::domain::satellites::preset;
use crate::domain::stations::StationIn;
use crate::ingest;
use estimator::sim::{simulate, Scenario};

const SCENARIO: &str = include_str!("../../examples/tumble.json");

/// The demo's ground station.
fn station() -> StationIn {
    StationIn {
        name: "Sirius, Sochi".into(),
        lat_deg: 43.4139,
        lon_deg: 39.9508,
        alt_m: 30.0,
        min_elevation_deg: 5.0,
        callsign: Some("R2ANF".into()),
    }
}

/// TLE line 1 with its epoch (columns 19–32, `YYDDD.DDDDDDDD`) set to `epoch` and its checksum
/// (column 69: the sum of the digits, minus signs counting 1, modulo 10) made anew.
pub fn with_epoch(line1: &str, epoch: chrono::DateTime<chrono::Utc>) -> String {
    use chrono::{Datelike, Timelike};
    let day = f64::from(epoch.ordinal())
        + (f64::from(epoch.num_seconds_from_midnight()) + f64::from(epoch.nanosecond()) * 1e-9)
            / 86_400.0;
    let field = format!("{:02}{:012.8}", epoch.year() % 100, day);
    let mut line: String = format!("{}{}{}", &line1[..18], field, &line1[32..68]);
    let sum: u32 = line
        .chars()
        .map(|c| match c {
            '-' => 1,
            c => c.to_digit(10).unwrap_or(0),
        })
        .sum();
    line.push(char::from_digit(sum % 10, 10).expect("a digit"));
    line
}

/// Seeds the demo when the database has no satellite; returns the admin token (valid
/// `token_days`) then.
pub async fn seed(pool: &Pool, token_days: u32) -> anyhow::Result<Option<String>> {
    if db::satellites::count(pool).await? > 0 {
        return Ok(None);
    }
    let (admin, token) = db::create_token(pool, "admin", Role::Admin, token_days).await?;
    let (sat, _) = preset("siriussat-1").expect("built-in preset");
    // A simulated SiriusSat-1 whose TLE has today's epoch, so that the next passes and their
    // countdown show at once; the demo pass is its last hour.
    let mut scenario: Scenario = serde_json::from_str(SCENARIO)?;
    let epoch = chrono::Utc::now()
        .date_naive()
        .and_hms_opt(0, 0, 0)
        .expect("midnight")
        .and_utc();
    let line1 = with_epoch(&scenario.tle[0], epoch);
    scenario.tle[0] = line1.clone();
    let start = (chrono::Utc::now() - chrono::Duration::seconds(scenario.duration_s as i64 + 600))
        .max(epoch);
    scenario.start = estimator::time::format_utc(&start);
    let tle = format!("SIRIUSSAT-1\n{line1}\n{}", scenario.tle[1]);
    let tle = tle.as_str();
    let sim = tokio::task::spawn_blocking(move || simulate(&scenario)).await??;
    let csv = sim.telemetry.to_csv();
    let parsed = ingest::Parsed {
        format: "csv",
        media_type: "text/csv",
        telemetry: sim.telemetry,
        frames: Vec::new(),
        clock: None,
    };
    let station = station().validated()?;
    let body = csv.as_bytes();
    crate::app::passes::seed_demo(pool, admin.id, sat, tle, &station, body, &parsed).await?;
    Ok(Some(token))
}

#[cfg(test)]
mod tests {
    /// Re-epoched, the preset's TLE parses (checksum included) with the new epoch, and the
    /// published line is unchanged when given its own epoch.
    #[test]
    fn a_tle_moved_to_another_epoch_parses_with_it() {
        let l1 = "1 43595U 98067PG  19297.76289908 +.00016989 +00000-0 +18100-3 0  9999";
        let l2 = "2 43595 051.6355 057.5809 0003042 242.1498 117.9189 15.64098836067869";
        let epoch = chrono::DateTime::parse_from_rfc3339("2026-12-14T00:00:00Z")
            .unwrap()
            .to_utc();
        let moved = super::with_epoch(l1, epoch);
        assert_eq!(&moved[18..32], "26348.00000000");
        let tle = estimator::orbit::Tle::parse(&format!("X\n{moved}\n{l2}")).unwrap();
        assert_eq!(tle.epoch(), epoch);
        let own = tle_epoch_of(l1);
        assert_eq!(super::with_epoch(l1, own), l1);
    }

    fn tle_epoch_of(l1: &str) -> chrono::DateTime<chrono::Utc> {
        let l2 = "2 43595 051.6355 057.5809 0003042 242.1498 117.9189 15.64098836067869";
        estimator::orbit::Tle::parse(&format!("X\n{l1}\n{l2}"))
            .unwrap()
            .epoch()
    }
}
