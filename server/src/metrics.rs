//! What the people on shift watch: Prometheus metrics (`GET /metrics`, OpenMetrics text) of the
//! HTTP requests by route and status, the run queue (depth, age of the oldest queued run), run
//! durations and outcomes, and the workers' heartbeat that `/readyz` reads.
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
    /// Unix seconds of the last sign of life of any worker (0: none yet).
    worker_heartbeat_s: AtomicI64,
    /// Serialises scrapes (the queue gauges are set just before encoding).
    scrape: Mutex<()>,
}

impl Default for Metrics {
    fn default() -> Self {
        let mut registry = Registry::with_prefix("magops");
        let http_requests = Family::<HttpLabels, Counter>::default();
        let http_seconds = Family::new_with_constructor(latency_histogram as HistogramMaker);
        let runs_finished = Family::<OutcomeLabels, Counter>::default();
        // 0.1 s to about 30 min.
        let run_seconds = Histogram::new(exponential_buckets(0.1, 2.0, 15));
        let queue_depth = Gauge::default();
        let oldest_queued_s = Gauge::<f64, AtomicU64>::default();
        let connections_open = Gauge::default();
        let connections_refused = Counter::default();
        let connections_idle_closed = Counter::default();
        let plot_renders = Counter::default();
        let tle_fetch_failures = Counter::default();
        registry.register(
            "http_requests",
            "HTTP requests answered, by matched route, method and status",
            http_requests.clone(),
        );
        registry.register(
            "http_request_duration_seconds",
            "Time to answer a request, by matched route",
            http_seconds.clone(),
        );
        registry.register(
            "runs_finished",
            "Reconstruction runs finished, by outcome (succeeded, failed, requeued)",
            runs_finished.clone(),
        );
        registry.register(
            "run_duration_seconds",
            "Wall-clock time of a reconstruction run",
            run_seconds.clone(),
        );
        registry.register(
            "run_queue_depth",
            "Runs queued, waiting for a worker",
            queue_depth.clone(),
        );
        registry.register(
            "run_queue_oldest_seconds",
            "Age of the oldest queued run (0 when none)",
            oldest_queued_s.clone(),
        );
        registry.register(
            "http_connections_open",
            "TCP connections being served",
            connections_open.clone(),
        );
        registry.register(
            "http_connections_refused",
            "TCP connections closed at once because --max-connections were open",
            connections_refused.clone(),
        );
        registry.register(
            "http_connections_idle_closed",
            "Connections closed because nothing moved on them for --idle-timeout-s",
            connections_idle_closed.clone(),
        );
        registry.register(
            "plot_renders",
            "Plots drawn (a cached plot, or one drawn for another request, is not counted)",
            plot_renders.clone(),
        );
        registry.register(
            "tle_fetch_failures",
            "Satellites whose TLE feed fetch failed (no answer, not 2xx, not OMM JSON of it)",
            tle_fetch_failures.clone(),
        );
        Self {
            registry,
            http_requests,
            http_seconds,
            runs_finished,
            run_seconds,
            connections_open,
            connections_refused,
            connections_idle_closed,
            plot_renders,
            tle_fetch_failures,
            queue_depth,
            oldest_queued_s,
            worker_heartbeat_s: AtomicI64::new(0),
            scrape: Mutex::new(()),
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
        let _one = self.scrape.lock().unwrap_or_else(|e| e.into_inner());
        self.queue_depth.set(queued);
        self.oldest_queued_s.set(oldest_queued_s);
        let mut out = String::new();
        // Writing to a String cannot fail.
        let _ = prometheus_client::encoding::text::encode(&mut out, &self.registry);
        out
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
    fn invented_methods_share_one_label() {
        use axum::http::Method;
        assert_eq!(super::method_label(&Method::PATCH), "PATCH");
        for m in ["M00001AAAA", "get", "PROPFIND", "BREW"] {
            let m = Method::from_bytes(m.as_bytes()).unwrap();
            assert_eq!(super::method_label(&m), "other", "{m}");
        }
    }
}
