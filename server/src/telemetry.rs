//! Logging: `MAGOPS_LOG` is the filter (`info` by default).
use tracing_subscriber::EnvFilter;

/// Installs the global subscriber (text on stderr).
pub fn init() {
    let filter = EnvFilter::try_from_env("MAGOPS_LOG").unwrap_or_else(|_| "info".into());
    tracing_subscriber::fmt().with_env_filter(filter).init();
}
