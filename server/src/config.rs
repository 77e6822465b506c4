//! The service's configuration: one struct, its defaults written once, read from the flags and
//! `MAGOPS_*` variables of `magops serve`.
use clap::Args;
use std::time::Duration;

/// Default database file.
pub const DEFAULT_DB: &str = "magops.db";
/// Default listening address (loopback only).
pub const DEFAULT_ADDR: &str = "127.0.0.1:8080";
/// Default largest request body [MiB].
pub const DEFAULT_MAX_BODY_MIB: usize = 32;
/// Default longest time a request may take before it is answered 408 [s].
pub const DEFAULT_REQUEST_TIMEOUT_S: u64 = 120;
/// Default lifetime of a new API token [days].
pub const DEFAULT_TOKEN_DAYS: u32 = 90;
/// Lifetime of an enrolment code [h].
pub const ENROLMENT_HOURS: u32 = 72;
/// Default longest span of one pass's telemetry [h].
pub const DEFAULT_MAX_PASS_HOURS: f64 = 24.0;
/// Default most runs one user may have queued or running.
pub const DEFAULT_MAX_QUEUED_RUNS: i64 = 32;
/// Gain designs that may run at once on one instance (each takes a core for seconds).
pub const DEFAULT_DESIGN_PERMITS: usize = 2;
/// Default wall-clock limit of one reconstruction run [s].
pub const DEFAULT_RUN_TIMEOUT_S: u64 = 120;
/// Default time a request's head (request line and headers) may take to arrive [s].
pub const DEFAULT_HEADER_TIMEOUT_S: f64 = 10.0;
/// Default time a connection may go without a byte either way, outside a handler at work [s].
pub const DEFAULT_IDLE_TIMEOUT_S: f64 = 60.0;
/// Default most connections served at once.
pub const DEFAULT_MAX_CONNECTIONS: usize = 1024;
/// Plots that may be drawn at once on one instance (each takes a core for up to a second).
pub const DEFAULT_RENDER_PERMITS: usize = 2;
/// Default lease of a claimed run: the worker renews it every third of it; a run whose
/// instance died is taken by another this long after its last renewal.
pub const DEFAULT_RUN_LEASE: Duration = Duration::from_secs(30);

/// How long a connection waits for SQLite's write lock before the request gives up with 503.
pub const BUSY_TIMEOUT: Duration = Duration::from_secs(10);
/// SiDS: how far from now a frame's reception `timestamp` may be [h].
pub const DEFAULT_SIDS_TIME_WINDOW_H: f64 = 24.0;
/// SiDS: frames one station may post per minute (a whole pass's backlog fits).
pub const DEFAULT_SIDS_FRAMES_PER_MINUTE: u32 = 120;
/// SiDS: live passes one station may hold open per satellite (a day's backlog of passes fits).
pub const DEFAULT_SIDS_OPEN_PASSES: i64 = 6;
/// How often the TLE feed is fetched [h] (0: never by itself; `POST /tle-source/fetch` still).
pub const DEFAULT_TLE_FETCH_HOURS: f64 = 6.0;

/// Service configuration (flags and `MAGOPS_*` variables of `magops serve`).
#[derive(Debug, Clone)]
pub struct Config {
    pub db_path: String,
    /// Reconstruction workers (each runs one pass at a time on a blocking thread). 0: this
    /// instance only serves the API and queues runs; whoever calls `jobs::run_next` on the same
    /// database (another instance, or a test) does them.
    pub workers: usize,
    /// Largest request body [bytes].
    pub max_body_bytes: usize,
    /// Seed SiriusSat-1, a station and a simulated pass on an empty database.
    pub demo: bool,
    /// Longest a request may take; the service answers 408 after it.
    pub request_timeout: Duration,
    /// Lifetime of a new API token [days].
    pub token_days: u32,
    /// Longest span of one pass's telemetry [s]; a longer upload is refused with 422.
    pub max_pass_span_s: f64,
    /// Wall-clock limit of one run; past it the run ends `failed`.
    pub run_timeout: Duration,
    /// Most runs one user may have queued or running; more are refused with 429.
    pub max_queued_runs: i64,
    /// Gain designs (seconds of CPU each) that may run at once; the next gets 503 with
    /// `Retry-After`. 0 leaves the design to other instances.
    pub design_permits: usize,
    /// Deliver webhook events and run their checks in the background (tests drive them).
    pub webhooks: bool,
    /// Where the demo seed writes the first admin token (mode 0600); `None`: next to the
    /// database, as `DB.admin-token`.
    pub admin_token_file: Option<String>,
    /// How long a claimed run is held without renewal (the worker renews it every third).
    pub run_lease: Duration,
    /// SiDS: a frame's reception time must lie within this of now (422 naming `timestamp`);
    /// `None` takes any time (replaying an archive).
    pub sids_time_window: Option<chrono::Duration>,
    /// SiDS: frames one station's tokens may post per minute; more get 429 with `Retry-After`.
    pub sids_frames_per_minute: u32,
    /// SiDS: live passes one station may hold open per satellite; a frame that would open
    /// another gets 429 until one closes.
    pub sids_open_passes: i64,
    /// Outbound connections (webhooks) may reach loopback, private, link-local and other
    /// internal addresses: for a receiver on site, and the tests.
    pub allow_private_targets: bool,
    /// How long a request's head may take to arrive, counted from when the connection is ready
    /// for one (its opening, or the end of the previous answer): a trickled head, and a
    /// connection kept open without a request, are closed after it.
    pub header_timeout: Duration,
    /// How long a connection may go without a byte read or written while no handler is at work
    /// on it (a body that stops coming, an answer the client does not read, silence); it is
    /// closed after it.
    pub idle_timeout: Duration,
    /// Most connections served at once; one more is answered 503 and closed at once.
    pub max_connections: usize,
    /// Plots drawn at once; other renders wait (one render per plot, window and size at a time).
    pub render_permits: usize,
    /// The URL browsers reach the service at (behind a TLS proxy, `https://…`): an https one
    /// makes the session cookie `Secure`.
    pub public_url: Option<String>,
    /// How often the TLE feed is fetched [h]; 0 turns the periodic fetch off.
    pub tle_fetch_hours: f64,
    /// The KISS TNC over TCP that `POST /uplinks/{id}/transmit` hands packages to; `None`:
    /// transmitting is off (503), packages leave by download only.
    pub tnc: Option<crate::radio::tnc::TncAddr>,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            db_path: DEFAULT_DB.into(),
            workers: 1,
            max_body_bytes: DEFAULT_MAX_BODY_MIB * 1024 * 1024,
            demo: true,
            request_timeout: Duration::from_secs(DEFAULT_REQUEST_TIMEOUT_S),
            token_days: DEFAULT_TOKEN_DAYS,
            max_pass_span_s: DEFAULT_MAX_PASS_HOURS * 3600.0,
            run_timeout: Duration::from_secs(DEFAULT_RUN_TIMEOUT_S),
            max_queued_runs: DEFAULT_MAX_QUEUED_RUNS,
            design_permits: DEFAULT_DESIGN_PERMITS,
            webhooks: true,
            admin_token_file: None,
            run_lease: DEFAULT_RUN_LEASE,
            sids_time_window: Some(chrono::Duration::milliseconds(
                (DEFAULT_SIDS_TIME_WINDOW_H * 3.6e6) as i64,
            )),
            sids_frames_per_minute: DEFAULT_SIDS_FRAMES_PER_MINUTE,
            sids_open_passes: DEFAULT_SIDS_OPEN_PASSES,
            allow_private_targets: false,
            header_timeout: Duration::from_secs_f64(DEFAULT_HEADER_TIMEOUT_S),
            idle_timeout: Duration::from_secs_f64(DEFAULT_IDLE_TIMEOUT_S),
            max_connections: DEFAULT_MAX_CONNECTIONS,
            render_permits: DEFAULT_RENDER_PERMITS,
            public_url: None,
            tle_fetch_hours: DEFAULT_TLE_FETCH_HOURS,
            tnc: None,
        }
    }
}

/// The flags of `magops serve`.
#[derive(Args, Debug)]
pub struct ServeArgs {
    /// Address to listen on.
    #[arg(long, env = "MAGOPS_ADDR", default_value = DEFAULT_ADDR)]
    pub addr: String,
    /// The database: a SQLite file (created if missing; or `sqlite://FILE`), or a
    /// `postgres://USER:PASSWORD@HOST/DB` URL for several instances sharing one database.
    #[arg(long, env = "MAGOPS_DB", default_value = DEFAULT_DB)]
    pub db: String,
    /// Reconstruction workers; 0 serves the API only and leaves the queue to another instance.
    #[arg(long, env = "MAGOPS_WORKERS", default_value_t = 1)]
    pub workers: usize,
    /// Largest request body [MiB].
    #[arg(long, env = "MAGOPS_MAX_BODY_MIB", default_value_t = DEFAULT_MAX_BODY_MIB)]
    pub max_body_mib: usize,
    /// Longest a request may take [s] (408 after it).
    #[arg(long, env = "MAGOPS_REQUEST_TIMEOUT_S", default_value_t = DEFAULT_REQUEST_TIMEOUT_S)]
    pub request_timeout_s: u64,
    /// Do not seed the demo satellite, station and pass on an empty database.
    #[arg(long, env = "MAGOPS_NO_DEMO")]
    pub no_demo: bool,
    /// Lifetime of a new API token [days].
    #[arg(long, env = "MAGOPS_TOKEN_DAYS", default_value_t = DEFAULT_TOKEN_DAYS)]
    pub token_days: u32,
    /// Longest span of one pass [h]; a longer upload is refused.
    #[arg(long, env = "MAGOPS_MAX_PASS_HOURS", default_value_t = DEFAULT_MAX_PASS_HOURS)]
    pub max_pass_hours: f64,
    /// Wall-clock limit of one reconstruction run [s].
    #[arg(long, env = "MAGOPS_RUN_TIMEOUT_S", default_value_t = DEFAULT_RUN_TIMEOUT_S)]
    pub run_timeout_s: u64,
    /// Most runs one user may have queued or running.
    #[arg(long, env = "MAGOPS_MAX_QUEUED_RUNS", default_value_t = DEFAULT_MAX_QUEUED_RUNS)]
    pub max_queued_runs: i64,
    /// Gain designs that may run at once (0: none on this instance).
    #[arg(long, env = "MAGOPS_DESIGN_PERMITS", default_value_t = DEFAULT_DESIGN_PERMITS)]
    pub design_permits: usize,
    /// Where the demo seed writes the first admin token (default: DB.admin-token, mode 0600).
    #[arg(long, env = "MAGOPS_ADMIN_TOKEN_FILE")]
    pub admin_token_file: Option<String>,
    /// Lease of a claimed run [s]: a run whose instance died is taken by another after it.
    #[arg(long, env = "MAGOPS_RUN_LEASE_S", default_value_t = 30.0)]
    pub run_lease_s: f64,
    /// SiDS: how far from now a frame's reception timestamp may be [h]; 0 takes any
    /// (replaying an archive).
    #[arg(long, env = "MAGOPS_SIDS_TIME_WINDOW_H", default_value_t = DEFAULT_SIDS_TIME_WINDOW_H)]
    pub sids_time_window_h: f64,
    /// SiDS: frames one station may post per minute (429 beyond).
    #[arg(long, env = "MAGOPS_SIDS_FRAMES_PER_MINUTE", default_value_t = DEFAULT_SIDS_FRAMES_PER_MINUTE)]
    pub sids_frames_per_minute: u32,
    /// SiDS: live passes one station may hold open per satellite (429 beyond).
    #[arg(long, env = "MAGOPS_SIDS_OPEN_PASSES", default_value_t = DEFAULT_SIDS_OPEN_PASSES)]
    pub sids_open_passes: i64,
    /// Let webhooks reach loopback, private and link-local addresses (a receiver on site).
    #[arg(long, env = "MAGOPS_ALLOW_PRIVATE_TARGETS")]
    pub allow_private_targets: bool,
    /// Time a request's head may take to arrive [s], from the connection's opening or the end
    /// of its previous answer (slowloris; a silent connection is closed after it too).
    #[arg(long, env = "MAGOPS_HEADER_TIMEOUT_S", default_value_t = DEFAULT_HEADER_TIMEOUT_S)]
    pub header_timeout_s: f64,
    /// Time a connection may go without a byte either way while no handler works on it [s].
    #[arg(long, env = "MAGOPS_IDLE_TIMEOUT_S", default_value_t = DEFAULT_IDLE_TIMEOUT_S)]
    pub idle_timeout_s: f64,
    /// Most connections served at once (one more is answered 503 and closed).
    #[arg(long, env = "MAGOPS_MAX_CONNECTIONS", default_value_t = DEFAULT_MAX_CONNECTIONS)]
    pub max_connections: usize,
    /// Plots drawn at once (the others wait).
    #[arg(long, env = "MAGOPS_RENDER_PERMITS", default_value_t = DEFAULT_RENDER_PERMITS)]
    pub render_permits: usize,
    /// The URL browsers reach the service at, e.g. `https://ops.example` behind a TLS proxy:
    /// an https URL makes the session cookie `Secure`.
    #[arg(long, env = "MAGOPS_PUBLIC_URL")]
    pub public_url: Option<String>,
    /// Fetch the TLE feed (PUT /api/v1/tle-source) every this many hours; 0: only on request.
    #[arg(long, env = "MAGOPS_TLE_FETCH_HOURS", default_value_t = DEFAULT_TLE_FETCH_HOURS)]
    pub tle_fetch_hours: f64,
    /// A KISS TNC over TCP to transmit approved uplinks through, `kiss+tcp://HOST:PORT`
    /// (Direwolf's KISS port is 8001); checked at startup. Unset: no transmitting.
    #[arg(long, env = "MAGOPS_TNC", value_parser = crate::radio::tnc::TncAddr::parse)]
    pub tnc: Option<crate::radio::tnc::TncAddr>,
    /// Once listening (and the database migrated), write the bound address (`127.0.0.1:41234`)
    /// and a newline to this file, atomically: what a script or a test waits for instead of
    /// reading the banner (with `--addr 127.0.0.1:0` it learns the port chosen). `worker`
    /// writes `worker PID` once started.
    #[arg(long, env = "MAGOPS_READY_FILE")]
    pub ready_file: Option<std::path::PathBuf>,
}

impl ServeArgs {
    /// The configuration these flags give.
    pub fn config(&self) -> Config {
        Config {
            db_path: self.db.clone(),
            workers: self.workers,
            max_body_bytes: self.max_body_mib.max(1) * 1024 * 1024,
            demo: !self.no_demo,
            request_timeout: Duration::from_secs(self.request_timeout_s.max(1)),
            token_days: self.token_days.max(1),
            max_pass_span_s: self.max_pass_hours.max(0.0) * 3600.0,
            run_timeout: Duration::from_secs(self.run_timeout_s.max(1)),
            max_queued_runs: self.max_queued_runs.max(1),
            design_permits: self.design_permits.min(64),
            webhooks: true,
            admin_token_file: self.admin_token_file.clone(),
            run_lease: Duration::from_secs_f64(self.run_lease_s.clamp(0.3, 86_400.0)),
            // 0 turns the check off; anything else not a positive number keeps the default.
            sids_time_window: {
                let h = self.sids_time_window_h;
                let h = if h.is_finite() && h > 0.0 {
                    h.min(1e6)
                } else {
                    DEFAULT_SIDS_TIME_WINDOW_H
                };
                (self.sids_time_window_h != 0.0)
                    .then(|| chrono::Duration::milliseconds((h * 3.6e6) as i64))
            },
            sids_frames_per_minute: self.sids_frames_per_minute.max(1),
            sids_open_passes: self.sids_open_passes.max(1),
            allow_private_targets: self.allow_private_targets,
            header_timeout: timeout_s(self.header_timeout_s),
            idle_timeout: timeout_s(self.idle_timeout_s),
            max_connections: self.max_connections.clamp(1, 1 << 20),
            render_permits: self.render_permits.clamp(1, 64),
            public_url: self.public_url.clone().filter(|u| !u.trim().is_empty()),
            // Anything not a finite number of at least 0 keeps the default; at most a year.
            tle_fetch_hours: if self.tle_fetch_hours.is_finite() && self.tle_fetch_hours >= 0.0 {
                self.tle_fetch_hours.min(8760.0)
            } else {
                DEFAULT_TLE_FETCH_HOURS
            },
            tnc: self.tnc.clone(),
        }
    }
}

/// A connection timeout from seconds: at least 0.1 s, at most a day (NaN: the longest).
fn timeout_s(s: f64) -> Duration {
    Duration::from_secs_f64(if s.is_nan() {
        86_400.0
    } else {
        s.clamp(0.1, 86_400.0)
    })
}
