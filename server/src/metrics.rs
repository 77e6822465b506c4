//! What the people on shift watch: Prometheus metrics (`GET /metrics`, OpenMetrics or the
//! classic text format, as the scraper asks) of the HTTP requests by route and status, the run
//! queue (depth, age of the oldest queued run), run durations and outcomes, the mission's state
//! read from the database at scrape time (TLE ages, uplinks and webhook outbox by state, frames
//! by station, live passes, last successful run), and the workers' heartbeat that `/readyz`
//! reads. Every metric is listed in docs/metrics.md.
use prometheus_client::encoding::EncodeLabelSet;
use prometheus_client::metrics::counter::Counter;
use prometheus_client::metrics::family::Family;
use prometheus_client::metrics::gauge::Gauge;
use prometheus_client::metrics::histogram::{exponential_buckets, Histogram};
use prometheus_client::registry::Registry;
use std::sync::atomic::{AtomicI64, AtomicU64, Ordering};
use std::sync::Mutex;

/// A request's labels: its matched route (not the path, so that ids do not make new series),
/// method (one of [`method_label`]'s, so that invented methods make no new series either) and
/// status.
#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct HttpLabels {
    pub route: String,
    pub method: String,
    pub status: u16,
}

/// A route's label.
#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct RouteLabels {
    pub route: String,
}

/// A satellite's label: its name (unique, and few per mission).
#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct SatelliteLabels {
    pub satellite: String,
}

/// A state's label (uplinks, webhook outbox).
#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct StateLabels {
    pub state: String,
}

/// An alarm's severity.
#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct SeverityLabels {
    pub severity: String,
}

/// A frame's station (its name) and decoded kind.
#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct FrameLabels {
    pub station: String,
    pub kind: String,
}

/// The two text formats `/metrics` answers in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// OpenMetrics 1.0 (`application/openmetrics-text; version=1.0.0`), ending in `# EOF`.
    OpenMetrics,
    /// Prometheus' classic text format (`text/plain; version=0.0.4`).
    Classic,
}

impl Format {
    /// OpenMetrics when the Accept header names it (as Prometheus does, ranked first), the
    /// classic format otherwise: a client that asks for nothing in particular (curl, an old
    /// scraper, `text/plain`) gets the format every Prometheus reads.
    pub fn negotiate(accept: Option<&str>) -> Self {
        let asks = accept.is_some_and(|a| {
            a.split(',').any(|part| {
                let mut params = part.split(';');
                let media = params.next().unwrap_or("").trim();
                // `q=0` means "not this one".
                let refused = params.any(|p| {
                    let p = p.trim();
                    p.strip_prefix("q=")
                        .and_then(|q| q.trim().parse::<f64>().ok())
                        .is_some_and(|q| q <= 0.0)
                });
                media.eq_ignore_ascii_case("application/openmetrics-text") && !refused
            })
        });
        if asks {
            Format::OpenMetrics
        } else {
            Format::Classic
        }
    }

    /// The answer's Content-Type.
    pub fn content_type(self) -> &'static str {
        match self {
            Format::OpenMetrics => "application/openmetrics-text; version=1.0.0; charset=utf-8",
            Format::Classic => "text/plain; version=0.0.4; charset=utf-8",
        }
    }
}

/// The classic text format of prometheus_client's OpenMetrics text. The two differ, for what
/// this registry holds (counters, gauges, histograms, no units, exemplars or `_created`), only
/// in that: a counter's family is named with `_total` in the classic format (its sample always
/// is, in both), since Prometheus' classic parser ties a `# TYPE` line to the samples of exactly
/// that name; `# UNIT` and `# EOF` do not exist there; `unknown` is `untyped`. Sample lines are
/// the same (label escaping, `+Inf`, floats). HELP texts are ours and hold no `\` or newline,
/// the only characters whose escaping differs.
pub fn to_classic(openmetrics: &str) -> String {
    let mut out = String::with_capacity(openmetrics.len());
    let mut help: Option<&str> = None;
    let flush_help = |out: &mut String, help: &mut Option<&str>| {
        if let Some(h) = help.take() {
            out.push_str(h);
            out.push('\n');
        }
    };
    for line in openmetrics.lines() {
        if line == "# EOF" || line.starts_with("# UNIT ") {
            continue;
        }
        if line.starts_with("# HELP ") {
            flush_help(&mut out, &mut help);
            help = Some(line);
            continue;
        }
        if let Some(rest) = line.strip_prefix("# TYPE ") {
            let (name, kind) = rest.rsplit_once(' ').unwrap_or((rest, "untyped"));
            let (family, kind) = match kind {
                "counter" if !name.ends_with("_total") => (format!("{name}_total"), kind),
                "unknown" => (name.to_string(), "untyped"),
                _ => (name.to_string(), kind),
            };
            if let Some(h) = help.take() {
                let text = h
                    .strip_prefix("# HELP ")
                    .and_then(|h| h.strip_prefix(name))
                    .unwrap_or("");
                out.push_str(&format!("# HELP {family}{text}\n"));
            }
            out.push_str(&format!("# TYPE {family} {kind}\n"));
            continue;
        }
        flush_help(&mut out, &mut help);
        out.push_str(line);
        out.push('\n');
    }
    flush_help(&mut out, &mut help);
    out
}

/// A finished run's outcome.
#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct OutcomeLabels {
    pub outcome: String,
}

type HistogramMaker = fn() -> Histogram;

/// The label of a request's method: the standard ones by name, anything else `other`. hyper
/// takes any token as a method, so labelling (or logging) it as sent would let a client grow
/// the series, the `/metrics` text and the log without bound.
pub fn method_label(method: &axum::http::Method) -> &'static str {
    use axum::http::Method;
    match *method {
        Method::GET => "GET",
        Method::POST => "POST",
        Method::PUT => "PUT",
        Method::PATCH => "PATCH",
        Method::DELETE => "DELETE",
        Method::HEAD => "HEAD",
        Method::OPTIONS => "OPTIONS",
        Method::CONNECT => "CONNECT",
        Method::TRACE => "TRACE",
        _ => "other",
    }
}

fn latency_histogram() -> Histogram {
    // 1 ms to about 16 s.
    Histogram::new(exponential_buckets(0.001, 2.0, 15))
}

/// The service's metrics.
pub struct Metrics {
    registry: Registry,
    http_requests: Family<HttpLabels, Counter>,
    http_seconds: Family<RouteLabels, Histogram, HistogramMaker>,
    runs_finished: Family<OutcomeLabels, Counter>,
    run_seconds: Histogram,
    connections_open: Gauge,
    connections_refused: Counter,
    connections_idle_closed: Counter,
    plot_renders: Counter,
    tle_fetch_failures: Counter,
    queue_depth: Gauge,
    oldest_queued_s: Gauge<f64, AtomicU64>,
    tle_age_s: Family<SatelliteLabels, Gauge<f64, AtomicU64>>,
    uplinks: Family<StateLabels, Gauge>,
    outbox: Family<StateLabels, Gauge>,
    frames: Family<FrameLabels, Counter>,
    live_passes: Gauge,
    last_success_s: Family<SatelliteLabels, Gauge<f64, AtomicU64>>,
    alarms_open: Family<SeverityLabels, Gauge>,
    /// Unix seconds of the last sign of life of any worker (0: none yet).
    worker_heartbeat_s: AtomicI64,
    /// Serialises scrapes (the queue gauges are set just before encoding).
    scrape: Mutex<()>,
}

/// `metric` registered in `registry` under `name` with `help`; the handle to update it.
fn registered<M: prometheus_client::registry::Metric + Clone>(
    registry: &mut Registry,
    name: &str,
    help: &str,
    metric: M,
) -> M {
    registry.register(name, help, metric.clone());
    metric
}

impl Default for Metrics {
    fn default() -> Self {
        let mut registry = Registry::with_prefix("magops");
        let r = &mut registry;
        // Each metric is registered as its field is built; the registry goes in last.
        Self {
            http_requests: registered(
                r,
                "http_requests",
                "HTTP requests answered, by matched route, method and status",
                Family::<HttpLabels, Counter>::default(),
            ),
            http_seconds: registered(
                r,
                "http_request_duration_seconds",
                "Time to answer a request, by matched route",
                Family::new_with_constructor(latency_histogram as HistogramMaker),
            ),
            runs_finished: registered(
                r,
                "runs_finished",
                "Reconstruction runs finished, by outcome (succeeded, failed, requeued, lost)",
                Family::<OutcomeLabels, Counter>::default(),
            ),
            // 0.1 s to about 30 min.
            run_seconds: registered(
                r,
                "run_duration_seconds",
                "Wall-clock time of a reconstruction run",
                Histogram::new(exponential_buckets(0.1, 2.0, 15)),
            ),
            queue_depth: registered(
                r,
                "run_queue_depth",
                "Runs queued, waiting for a worker",
                Gauge::default(),
            ),
            oldest_queued_s: registered(
                r,
                "run_queue_oldest_seconds",
                "Age of the oldest queued run (0 when none)",
                Gauge::<f64, AtomicU64>::default(),
            ),
            connections_open: registered(
                r,
                "http_connections_open",
                "TCP connections being served",
                Gauge::default(),
            ),
            connections_refused: registered(
                r,
                "http_connections_refused",
                "TCP connections closed at once because --max-connections were open",
                Counter::default(),
            ),
            connections_idle_closed: registered(
                r,
                "http_connections_idle_closed",
                "Connections closed because nothing moved on them for --idle-timeout-s",
                Counter::default(),
            ),
            plot_renders: registered(
                r,
                "plot_renders",
                "Plots drawn (a cached plot, or one drawn for another request, is not counted)",
                Counter::default(),
            ),
            tle_fetch_failures: registered(
                r,
                "tle_fetch_failures",
                "Satellites whose TLE feed fetch failed (no answer, not 2xx, not OMM JSON of it)",
                Counter::default(),
            ),
            tle_age_s: registered(
                r,
                "tle_age_seconds",
                "Age of the newest TLE/OMM of each satellite: now minus its epoch",
                Family::<SatelliteLabels, Gauge<f64, AtomicU64>>::default(),
            ),
            uplinks: registered(
                r,
                "uplinks",
                "Uplink packages by state (draft: awaiting approval)",
                Family::<StateLabels, Gauge>::default(),
            ),
            outbox: registered(
                r,
                "webhook_outbox",
                "Webhook events by state (pending: not yet delivered, gave_up: retries exhausted)",
                Family::<StateLabels, Gauge>::default(),
            ),
            frames: registered(
                r,
                "frames",
                "Frames stored, by station and decoded kind (a SiDS frame once per station heard)",
                Family::<FrameLabels, Counter>::default(),
            ),
            live_passes: registered(
                r,
                "live_passes",
                "SiDS passes still open to new frames",
                Gauge::default(),
            ),
            last_success_s: registered(
                r,
                "last_success_timestamp_seconds",
                "Unix time the newest succeeded reconstruction run of each satellite finished",
                Family::<SatelliteLabels, Gauge<f64, AtomicU64>>::default(),
            ),
            alarms_open: registered(
                r,
                "alarms_open",
                "Housekeeping alarms open (not yet acknowledged), by severity (warning, critical)",
                Family::<SeverityLabels, Gauge>::default(),
            ),
            worker_heartbeat_s: AtomicI64::new(0),
            scrape: Mutex::new(()),
            registry,
        }
    }
}

impl Metrics {
    /// Counts an answered request.
    pub fn request(&self, route: &str, method: &str, status: u16, seconds: f64) {
        let route = route.to_string();
        self.http_requests
            .get_or_create(&HttpLabels {
                route: route.clone(),
                method: method.to_string(),
                status,
            })
            .inc();
        self.http_seconds
            .get_or_create(&RouteLabels { route })
            .observe(seconds);
    }

    /// Counts a finished run.
    pub fn run_finished(&self, outcome: &str, seconds: f64) {
        self.runs_finished
            .get_or_create(&OutcomeLabels {
                outcome: outcome.to_string(),
            })
            .inc();
        self.run_seconds.observe(seconds);
    }

    /// A connection is being served (+1) or has ended (-1).
    pub fn connection_open(&self, delta: i64) {
        self.connections_open.inc_by(delta);
    }

    /// A connection was closed at once: the connection cap was reached.
    pub fn connection_refused(&self) {
        self.connections_refused.inc();
    }

    /// A connection was closed by the idle timeout.
    pub fn connection_idle_closed(&self) {
        self.connections_idle_closed.inc();
    }

    /// A plot is being drawn.
    pub fn plot_rendered(&self) {
        self.plot_renders.inc();
    }

    /// A satellite's TLE feed fetch failed.
    pub fn tle_fetch_failed(&self) {
        self.tle_fetch_failures.inc();
    }

    /// A worker is alive.
    pub fn heartbeat(&self) {
        self.worker_heartbeat_s
            .store(chrono::Utc::now().timestamp(), Ordering::Relaxed);
    }

    /// Seconds since a worker last showed life (`None`: never).
    pub fn heartbeat_age_s(&self) -> Option<i64> {
        match self.worker_heartbeat_s.load(Ordering::Relaxed) {
            0 => None,
            t => Some(chrono::Utc::now().timestamp() - t),
        }
    }

    /// The OpenMetrics text with the queue as given.
    pub fn encode(&self, queued: i64, oldest_queued_s: f64) -> String {
        self.scrape(queued, oldest_queued_s, None, Format::OpenMetrics)
    }

    /// The text of a scrape in `format`, with the queue and the mission's state as read.
    pub fn scrape(
        &self,
        queued: i64,
        oldest_queued_s: f64,
        mission: Option<&crate::db::metrics::MissionStats>,
        format: Format,
    ) -> String {
        let _one = self.scrape.lock().unwrap_or_else(|e| e.into_inner());
        self.queue_depth.set(queued);
        self.oldest_queued_s.set(oldest_queued_s);
        if let Some(m) = mission {
            self.set_mission(m);
        }
        let mut out = String::new();
        // Writing to a String cannot fail.
        let _ = prometheus_client::encoding::text::encode(&mut out, &self.registry);
        match format {
            Format::OpenMetrics => out,
            Format::Classic => to_classic(&out),
        }
    }

    /// The database's state into the gauges. The per-satellite gauges are rebuilt, so that a
    /// deleted satellite's series goes; the frame counters only rise to the table's counts
    /// (every instance on one database shows the same totals, and a restart starts them at
    /// the count, which `rate()` takes as a first sample, not as an increase).
    fn set_mission(&self, m: &crate::db::metrics::MissionStats) {
        let now = chrono::Utc::now();
        self.tle_age_s.clear();
        for (satellite, epoch) in &m.newest_epoch {
            if let Ok(t) = estimator::time::parse_utc(epoch) {
                let age = (now - t).num_milliseconds() as f64 / 1e3;
                self.tle_age_s
                    .get_or_create(&SatelliteLabels {
                        satellite: satellite.clone(),
                    })
                    .set(age);
            }
        }
        for (family, rows) in [(&self.uplinks, &m.uplinks), (&self.outbox, &m.outbox)] {
            family.clear();
            for (state, n) in rows {
                family
                    .get_or_create(&StateLabels {
                        state: state.clone(),
                    })
                    .set(*n);
            }
        }
        for (station, kind, n) in &m.frames {
            let counter = self.frames.get_or_create(&FrameLabels {
                station: station.clone(),
                kind: kind.clone(),
            });
            let n = u64::try_from(*n).unwrap_or(0);
            let have = counter.get();
            if n > have {
                counter.inc_by(n - have);
            }
        }
        self.live_passes.set(m.live_passes);
        self.alarms_open.clear();
        for (severity, n) in &m.alarms_open {
            self.alarms_open
                .get_or_create(&SeverityLabels {
                    severity: severity.clone(),
                })
                .set(*n);
        }
        self.last_success_s.clear();
        for (satellite, finished) in &m.last_success {
            if let Ok(t) = estimator::time::parse_utc(finished) {
                self.last_success_s
                    .get_or_create(&SatelliteLabels {
                        satellite: satellite.clone(),
                    })
                    .set(t.timestamp_millis() as f64 / 1e3);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn requests_and_runs_appear_in_the_text() {
        let m = super::Metrics::default();
        m.request("/api/v1/runs/{id}", "GET", 200, 0.004);
        m.request("/api/v1/runs/{id}", "GET", 200, 0.002);
        m.plot_rendered();
        m.run_finished("succeeded", 3.5);
        let text = m.encode(4, 12.5);
        assert!(text.contains(r#"magops_http_requests_total{route="/api/v1/runs/{id}",method="GET",status="200"} 2"#), "{text}");
        assert!(
            text.contains(r#"magops_runs_finished_total{outcome="succeeded"} 1"#),
            "{text}"
        );
        assert!(text.contains("magops_run_queue_depth 4"), "{text}");
        assert!(
            text.contains("magops_run_queue_oldest_seconds 12.5"),
            "{text}"
        );
        assert!(text.contains("magops_plot_renders_total 1"), "{text}");
        assert!(text.ends_with("# EOF\n"));
    }

    #[test]
    fn the_classic_text_names_counters_with_total_and_has_no_eof() {
        let m = super::Metrics::default();
        m.request("/healthz", "GET", 200, 0.001);
        let classic = super::to_classic(&m.encode(0, 0.0));
        assert!(!classic.contains("# EOF"), "{classic}");
        assert!(
            classic.contains("# HELP magops_http_requests_total HTTP requests answered"),
            "{classic}"
        );
        assert!(
            classic.contains("# TYPE magops_http_requests_total counter\n"),
            "{classic}"
        );
        assert!(classic.contains("# TYPE magops_run_queue_depth gauge\n"));
        assert!(classic.contains("# TYPE magops_http_request_duration_seconds histogram\n"));
    }

    #[test]
    fn openmetrics_only_when_asked_for() {
        use super::Format::{Classic, OpenMetrics};
        for (accept, want) in [
            (None, Classic),
            (Some("text/plain;version=0.0.4"), Classic),
            (Some("*/*"), Classic),
            (
                Some("application/openmetrics-text;version=1.0.0"),
                OpenMetrics,
            ),
            (
                Some("text/plain;q=0.5, Application/OpenMetrics-Text; version=0.0.1;q=0.75"),
                OpenMetrics,
            ),
            (
                Some("application/openmetrics-text;q=0, text/plain"),
                Classic,
            ),
        ] {
            assert_eq!(super::Format::negotiate(accept), want, "{accept:?}");
        }
    }

    #[test]
    fn invented_methods_share_one_label() {
        use axum::http::Method;
        assert_eq!(super::method_label(&Method::PATCH), "PATCH");
        for m in ["M00001AAAA", "get", "PROPFIND", "BREW"] {
            let m = Method::from_bytes(m.as_bytes()).unwrap();
            assert_eq!(super::method_label(&m), "other", "{m}");
        }
    }
}
