//! Logging: `MAGOPS_LOG` is the filter (`info` by default), `MAGOPS_LOG_FORMAT` the format:
//! `text` (the default, for people) or `json` (one object a line, for log collectors).
use tracing_subscriber::EnvFilter;

/// The log line format.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LogFormat {
    Text,
    Json,
}

impl LogFormat {
    /// `MAGOPS_LOG_FORMAT`: `json` for JSON, anything else (or nothing) for text.
    pub fn from_env() -> Self {
        match std::env::var("MAGOPS_LOG_FORMAT") {
            Ok(v) if v.eq_ignore_ascii_case("json") => LogFormat::Json,
            _ => LogFormat::Text,
        }
    }
}

/// Installs the global subscriber (on stdout, as before).
pub fn init() {
    let filter = EnvFilter::try_from_env("MAGOPS_LOG").unwrap_or_else(|_| "info".into());
    // Colour only for a person at a terminal: escape codes in a file or a collector's pipe
    // are noise (and break grep).
    use std::io::IsTerminal;
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_ansi(std::io::stdout().is_terminal());
    match LogFormat::from_env() {
        LogFormat::Text => builder.init(),
        LogFormat::Json => builder.json().init(),
    }
}
