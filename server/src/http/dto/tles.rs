//! TLEs and the mission's TLE feed: an element set as listed, the feed, what a fetch did.
use crate::db;
use crate::jobs::tle_fetch;
use serde::Serialize;
use utoipa::ToSchema;

#[derive(Debug, Clone, Serialize, ToSchema)]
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
    #[serde(serialize_with = "db::tles::omm_object")]
    #[schema(value_type = Option<Object>)]
    pub omm: Option<String>,
}

impl From<db::tles::TleRow> for TleRow {
    fn from(t: db::tles::TleRow) -> Self {
        let db::tles::TleRow {
            id,
            name,
            line1,
            line2,
            epoch_utc,
            omm,
        } = t;
        Self {
            id,
            name,
            line1,
            line2,
            epoch_utc,
            omm,
        }
    }
}

/// The mission's TLE feed: a URL with `{norad}`, and when it is fetched.
#[derive(Debug, Clone, Serialize, ToSchema)]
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

impl From<db::tles::TleSourceRow> for TleSourceRow {
    fn from(s: db::tles::TleSourceRow) -> Self {
        let db::tles::TleSourceRow {
            url,
            set_by,
            set_at,
            next_fetch_at,
            last_fetch_at,
        } = s;
        Self {
            url,
            set_by,
            set_at,
            next_fetch_at,
            last_fetch_at,
        }
    }
}

/// What a fetch did for one satellite.
#[derive(Debug, Serialize, ToSchema)]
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

impl From<tle_fetch::SatelliteFetch> for SatelliteFetch {
    fn from(f: tle_fetch::SatelliteFetch) -> Self {
        let tle_fetch::SatelliteFetch {
            satellite_id,
            norad_id,
            stored,
            already_stored,
            error,
        } = f;
        Self {
            satellite_id,
            norad_id,
            stored,
            already_stored,
            error,
        }
    }
}

/// What a fetch did.
#[derive(Debug, Serialize, ToSchema)]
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

impl From<tle_fetch::FetchReport> for FetchReport {
    fn from(r: tle_fetch::FetchReport) -> Self {
        let tle_fetch::FetchReport {
            source,
            fetched_at,
            stored,
            failures,
            satellites,
        } = r;
        Self {
            source,
            fetched_at,
            stored,
            failures,
            satellites: satellites.into_iter().map(Into::into).collect(),
        }
    }
}
