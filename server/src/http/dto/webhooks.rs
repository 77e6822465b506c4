//! The mission's webhook as shown.
use crate::db;
use serde::Serialize;
use utoipa::ToSchema;

/// The webhook as configured (its secret is never read back into it).
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct WebhookRow {
    pub url: String,
    pub set_by: Option<String>,
    pub set_at: String,
    /// The event kinds delivered (`run.failed`, or a family, `run.*`); `null`: every kind.
    pub events: Option<Vec<String>>,
    /// The signing secret, in the answer to the `PUT` that generated it only: it is never
    /// shown again.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub secret: Option<String>,
}

impl From<db::webhooks::WebhookRow> for WebhookRow {
    fn from(w: db::webhooks::WebhookRow) -> Self {
        let db::webhooks::WebhookRow {
            url,
            set_by,
            set_at,
            events,
            secret,
        } = w;
        Self {
            url,
            set_by,
            set_at,
            events,
            secret,
        }
    }
}
