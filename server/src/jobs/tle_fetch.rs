//! The TLE feed: the mission's `tle_source` URL, with `{norad}` standing for each satellite's
//! NORAD id (CelesTrak GP's `https://celestrak.org/NORAD/elements/gp.php?CATNR={norad}&FORMAT=json`
//! is the model), fetched for every satellite that has a NORAD id every `--tle-fetch-hours` and
//! on `POST /api/v1/tle-source/fetch`. Answers are OMM JSON, kept as OMM (so six-digit
//! catalogue numbers work); each epoch a satellite does not have yet is stored once and
//! audited (`tle.fetch`); a failure is audited (`tle.fetch_failed`), queued as the webhook event
//! `tle.fetch_failed` and counted (`magops_tle_fetch_failures_total`). Every request goes under
//! the outbound rule of `crate::outbound` (docs/tle-feed.md).
use crate::db::{self, DbResult, Pool};
use crate::domain::satellites::{is_xml, omm_orbits};
use crate::metrics::Metrics;
use crate::outbound::{get_capped, redacted, Outbound};
use chrono::{DateTime, Utc};
use estimator::time::format_utc;
use serde::Serialize;
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::watch;

/// The placeholder of the NORAD id in the feed's URL.
pub const PLACEHOLDER: &str = "{norad}";
/// Largest answer read for one satellite: CelesTrak's OMM JSON of one object is under 1 KiB.
pub const MAX_ANSWER_BYTES: usize = 1 << 20;
/// How long one satellite's request may take, answer included.
pub const FETCH_TIMEOUT: Duration = Duration::from_secs(20);
/// Longest URL kept.
const MAX_URL: usize = 2000;
/// How often the periodic fetch looks whether it is due (at most; a shorter period looks
/// once a period).
const LOOK_EVERY: Duration = Duration::from_secs(60);

/// One fetch at a time in this process: the job and a request, or two requests, would fetch
/// the same URLs twice (storage would still be once per epoch).
static RUNNING: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());

/// What a fetch did for one satellite.
#[derive(Debug, Serialize)]
pub struct SatelliteFetch {
    pub satellite_id: i64,
    pub norad_id: i64,
    /// Epochs stored by this fetch (new ones).
    pub stored: Vec<String>,
    /// Element sets in the answer whose epoch the satellite had already.
    pub already_stored: usize,
    /// Why it failed (audited, and the webhook event `tle.fetch_failed`); `null` when it did not.
    pub error: Option<String>,
}

/// What a fetch did.
#[derive(Debug, Serialize)]
pub struct FetchReport {
    /// The feed's scheme and host (its path and query are not repeated).
    pub source: String,
    pub fetched_at: String,
    /// Element sets stored, over all satellites.
    pub stored: usize,
    /// Satellites whose fetch failed.
    pub failures: usize,
    pub satellites: Vec<SatelliteFetch>,
}

/// The URL for one satellite.
pub fn url_for(template: &str, norad: i64) -> String {
    template.replace(PLACEHOLDER, &norad.to_string())
}

/// The URL a feed may have: at most 2000 characters, no space or control character, `{norad}`
/// in it, and http(s) with a host under the outbound rule (checked with a NORAD id in place).
pub fn check_url(url: &str, outbound: &Outbound) -> Result<(), String> {
    if url.len() > MAX_URL || url.chars().any(|c| c.is_whitespace() || c.is_control()) {
        return Err(format!(
            "the URL is malformed (at most {MAX_URL} characters, no spaces)"
        ));
    }
    if !url.contains(PLACEHOLDER) {
        return Err(format!(
            "`{url}` has no `{PLACEHOLDER}`: it stands for each satellite's NORAD id (gp.php?CATNR={PLACEHOLDER}&FORMAT=json)"
        ));
    }
    crate::jobs::webhooks::check_url(&url_for(url, 25544), outbound)
}

/// The element sets of one answer, or why they are not usable: a status other than 2xx, XML,
/// anything not OMM JSON, no element set, or one of another NORAD id.
fn elements_of(
    answer: Result<(u16, Vec<u8>), String>,
    norad: i64,
) -> Result<Vec<estimator::orbit::Tle>, String> {
    let (status, body) = answer?;
    if !(200..300).contains(&status) {
        return Err(format!("the feed answered HTTP {status}"));
    }
    if is_xml(None, &body) {
        return Err("the feed answered XML, not OMM JSON (ask for FORMAT=json)".into());
    }
    let orbits = omm_orbits(&body).map_err(|e| {
        // CelesTrak answers an unknown CATNR with the text "No GP data found".
        let start: String = String::from_utf8_lossy(&body[..body.len().min(40)])
            .chars()
            .map(|c| if c.is_control() { ' ' } else { c })
            .collect();
        format!(
            "the feed's answer is not OMM JSON ({}; it starts `{}`)",
            e.0.detail,
            start.trim()
        )
    })?;
    if orbits.is_empty() {
        return Err("the feed's answer holds no element set".into());
    }
    if let Some(other) = orbits.iter().find(|t| t.norad_id() != norad as u64) {
        return Err(format!(
            "the feed answered elements of NORAD {}, not {norad}",
            other.norad_id()
        ));
    }
    Ok(orbits)
}

/// Fetches one satellite and stores (or reports) what came, in one write transaction.
async fn fetch_one(
    pool: &Pool,
    outbound: &Outbound,
    template: &str,
    (satellite_id, name, norad): (i64, String, i64),
    user: Option<i64>,
    metrics: Option<&Metrics>,
) -> DbResult<SatelliteFetch> {
    let url = url_for(template, norad);
    let answer = get_capped(outbound, &url, MAX_ANSWER_BYTES, FETCH_TIMEOUT).await;
    let parsed = elements_of(answer, norad);
    let source = redacted(template);
    let fed = crate::app::tles::Fed {
        satellite_id,
        name: &name,
        norad,
        source: &source,
        user,
    };
    let out = crate::app::tles::store_fed(pool, &fed, parsed, || {
        if let Some(m) = metrics {
            m.tle_fetch_failed();
        }
    })
    .await?;
    Ok(SatelliteFetch {
        satellite_id,
        norad_id: norad,
        stored: out.stored,
        already_stored: out.already_stored,
        error: out.error,
    })
}

/// Fetches the feed `template` for every satellite with a NORAD id, one after the other, as
/// `user` (`None`: the job). Waits for a fetch already under way in this process.
pub async fn fetch_all(
    pool: &Pool,
    outbound: &Outbound,
    template: &str,
    user: Option<i64>,
    metrics: Option<&Metrics>,
) -> DbResult<FetchReport> {
    let _one = RUNNING.lock().await;
    let at = format_utc(&Utc::now());
    let mut satellites = Vec::new();
    for sat in db::tles::fed_satellites(pool).await? {
        satellites.push(fetch_one(pool, outbound, template, sat, user, metrics).await?);
    }
    crate::app::tles::mark_fetched(pool, &at).await?;
    Ok(FetchReport {
        source: redacted(template),
        fetched_at: at,
        stored: satellites.iter().map(|s| s.stored.len()).sum(),
        failures: satellites.iter().filter(|s| s.error.is_some()).count(),
        satellites,
    })
}

/// The periodic fetch at `now`, when it is due and this caller claims it (of several instances
/// one does): the fetch's report, or `None` when not due or no feed is set.
pub async fn run_due(
    pool: &Pool,
    outbound: &Outbound,
    period: Duration,
    metrics: Option<&Metrics>,
    now: DateTime<Utc>,
) -> DbResult<Option<FetchReport>> {
    let next = now + chrono::Duration::from_std(period).unwrap_or(chrono::Duration::hours(6));
    let Some(url) = db::tles::claim_fetch(pool, &format_utc(&now), &format_utc(&next)).await?
    else {
        return Ok(None);
    };
    Ok(Some(fetch_all(pool, outbound, &url, None, metrics).await?))
}

/// The periodic fetch in the background every `hours` (0 or less: none) until `shutdown` turns
/// true.
pub fn spawn(
    pool: Pool,
    mut shutdown: watch::Receiver<bool>,
    hours: f64,
    allow_private_targets: bool,
    metrics: Option<Arc<Metrics>>,
) -> Option<tokio::task::JoinHandle<()>> {
    if !(hours.is_finite() && hours > 0.0) {
        return None;
    }
    let period = Duration::from_secs_f64(hours * 3600.0);
    let outbound = Outbound::new(allow_private_targets);
    Some(tokio::spawn(async move {
        let mut tick = tokio::time::interval(period.min(LOOK_EVERY));
        loop {
            tokio::select! {
                _ = tick.tick() => {
                    if let Err(e) = run_due(&pool, &outbound, period, metrics.as_deref(), Utc::now()).await {
                        tracing::warn!("TLE feed: {e}");
                    }
                }
                _ = shutdown.changed() => break,
            }
        }
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn feed_urls_need_the_placeholder_and_the_outbound_rule() {
        let out = Outbound::new(false);
        let ok = "https://celestrak.org/NORAD/elements/gp.php?CATNR={norad}&FORMAT=json";
        assert!(check_url(ok, &out).is_ok());
        assert_eq!(
            url_for(ok, 123456),
            "https://celestrak.org/NORAD/elements/gp.php?CATNR=123456&FORMAT=json"
        );
        for (bad, why) in [
            (
                "https://celestrak.org/NORAD/elements/gp.php?CATNR=25544",
                "has no `{norad}`",
            ),
            (
                "ftp://celestrak.org/{norad}",
                "is not an http:// or https:// URL",
            ),
            (
                "http://127.0.0.1:8080/gp?CATNR={norad}",
                "127.0.0.1 is loopback",
            ),
            (
                "http://169.254.169.254/{norad}",
                "169.254.169.254 is link-local",
            ),
            ("https://celestrak.org/ {norad}", "the URL is malformed"),
        ] {
            let error = check_url(bad, &out).expect_err(bad);
            assert!(error.contains(why), "{bad}: {error}");
        }
        assert!(check_url(
            "http://127.0.0.1:8080/gp?CATNR={norad}",
            &Outbound::new(true)
        )
        .is_ok());
    }

    #[test]
    fn answers_that_are_not_omm_json_of_the_satellite_are_failures() {
        let err = |status, body: &str| {
            elements_of(Ok((status, body.as_bytes().to_vec())), 25544).unwrap_err()
        };
        assert_eq!(err(500, "oops"), "the feed answered HTTP 500");
        assert!(
            err(200, "No GP data found").contains("not OMM JSON"),
            "{}",
            err(200, "No GP data found")
        );
        assert!(err(200, "<ndm><omm/></ndm>").contains("XML"));
        assert!(err(200, "[]").contains("no element set"));
        assert_eq!(
            elements_of(Err("the connection failed".into()), 1).unwrap_err(),
            "the connection failed"
        );
    }
}
