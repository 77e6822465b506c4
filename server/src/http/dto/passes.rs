//! Passes, runs and SiDS frames: the on-board clock's offset, a run's status, the SiDS form
//! and what taking a frame did, an upload's frames and a frame's receptions.
use crate::db;
use crate::domain::{clock, runs};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// The on-board clock's offset over a pass.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, ToSchema)]
pub struct ClockOffset {
    /// Median over the frames of (reception − on-board) [s]: added to the on-board times.
    pub offset_s: f64,
    /// Largest |(reception − on-board) − offset_s| over the frames [s].
    pub spread_s: f64,
    /// Frames that carried both times.
    pub frames: usize,
    /// [`MAX_CLOCK_SPREAD_S`]: above it the offset is not constant and no run is queued.
    pub max_spread_s: f64,
}

impl From<clock::ClockOffset> for ClockOffset {
    fn from(c: clock::ClockOffset) -> Self {
        Self {
            offset_s: c.offset_s,
            spread_s: c.spread_s,
            frames: c.frames,
            max_spread_s: c.max_spread_s,
        }
    }
}

/// Where a run is in the queue.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum RunStatus {
    Queued,
    Running,
    Succeeded,
    Failed,
}

impl From<runs::RunStatus> for RunStatus {
    fn from(s: runs::RunStatus) -> Self {
        match s {
            runs::RunStatus::Queued => RunStatus::Queued,
            runs::RunStatus::Running => RunStatus::Running,
            runs::RunStatus::Succeeded => RunStatus::Succeeded,
            runs::RunStatus::Failed => RunStatus::Failed,
        }
    }
}

impl From<RunStatus> for runs::RunStatus {
    fn from(s: RunStatus) -> Self {
        match s {
            RunStatus::Queued => runs::RunStatus::Queued,
            RunStatus::Running => runs::RunStatus::Running,
            RunStatus::Succeeded => runs::RunStatus::Succeeded,
            RunStatus::Failed => runs::RunStatus::Failed,
        }
    }
}

impl std::fmt::Display for RunStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        runs::RunStatus::from(*self).fmt(f)
    }
}

/// The SiDS form. The schema states what [`SidsForm::validated`] takes.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(rename_all = "camelCase")]
pub struct SidsForm {
    /// 1–999999999.
    #[serde(rename = "noradID")]
    #[schema(pattern = r"^\s*0*[1-9][0-9]{0,8}\s*$")]
    pub norad_id: String,
    /// The receiving station: its callsign (1–6 letters or digits, optional -SSID 0–15, as
    /// gr-satellites sends it) or a station's name (as the SatNOGS network sends it), at most
    /// [`MAX_SOURCE_CHARS`] printable characters.
    #[schema(min_length = 1, max_length = 64)]
    pub source: String,
    /// When the frame was received: RFC 3339, or without a zone (read as UTC).
    pub timestamp: String,
    /// The frame as hex (1–512 bytes).
    #[schema(pattern = r"^([0-9A-Fa-f]{2}){1,512}$")]
    pub frame: String,
    /// Only `longLat` (then `longitude` and `latitude`).
    #[serde(default)]
    #[schema(value_type = String, pattern = "^longLat$")]
    pub locator: Option<String>,
    /// Degrees: `12.3456E`, `12.3456W` or signed decimal, at most 180.
    #[serde(default)]
    #[schema(value_type = String, pattern = r"^(-?(180(\.0+)?|(1[0-7][0-9]|[0-9]{1,2})(\.[0-9]+)?)|(180(\.0+)?|(1[0-7][0-9]|[0-9]{1,2})(\.[0-9]+)?)[EWew])$")]
    pub longitude: Option<String>,
    /// Degrees: `12.3456N`, `12.3456S` or signed decimal, at most 90.
    #[serde(default)]
    #[schema(value_type = String, pattern = r"^(-?(90(\.0+)?|[0-8]?[0-9](\.[0-9]+)?)|(90(\.0+)?|[0-8]?[0-9](\.[0-9]+)?)[NSns])$")]
    pub latitude: Option<String>,
}

impl From<SidsForm> for crate::app::live::SidsForm {
    fn from(f: SidsForm) -> Self {
        Self {
            norad_id: f.norad_id,
            source: f.source,
            timestamp: f.timestamp,
            frame: f.frame,
            locator: f.locator,
            longitude: f.longitude,
            latitude: f.latitude,
        }
    }
}

/// What taking a frame did.
#[derive(Debug, Serialize, ToSchema)]
pub struct Taken {
    pub pass_id: i64,
    pub frame_index: i64,
    /// Another station's copy of a frame already stored: only the reception was added.
    pub duplicate: bool,
    /// `extended_beacon`, `all_zero_sensors`, `beacon` or `error`.
    pub kind: String,
}

impl From<crate::app::live::Taken> for Taken {
    fn from(t: crate::app::live::Taken) -> Self {
        Self {
            pass_id: t.pass_id,
            frame_index: t.frame_index,
            duplicate: t.duplicate,
            kind: t.kind,
        }
    }
}

/// One frame of a raw-frame upload and what became of it.
#[derive(Debug, Clone, Serialize, ToSchema)]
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
}

impl From<crate::ingest::FrameReport> for FrameReport {
    fn from(f: crate::ingest::FrameReport) -> Self {
        let crate::ingest::FrameReport {
            index,
            kind,
            error,
            received_utc,
            onboard_utc,
            // Never in the answer (`#[serde(skip)]` there): what is stored.
            decoded: _,
            raw: _,
        } = f;
        Self {
            index,
            kind,
            error,
            received_utc,
            onboard_utc,
        }
    }
}

/// One reception of a frame: which station heard it, when, and where it said it was.
#[derive(Debug, Clone, Serialize, ToSchema)]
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

impl From<db::passes::ReceptionRow> for ReceptionRow {
    fn from(r: db::passes::ReceptionRow) -> Self {
        let db::passes::ReceptionRow {
            key,
            frame,
            station_id,
            station,
            source,
            received_utc,
            latitude,
            longitude,
            reported_at,
        } = r;
        Self {
            key,
            frame,
            station_id,
            station,
            source,
            received_utc,
            latitude,
            longitude,
            reported_at,
        }
    }
}
