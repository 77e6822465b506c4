//! The kinds of problem the API answers (RFC 9457 §3.1): each has one `type` URI, a relative
//! reference `/problems/{slug}` that this service serves as a short page
//! (`GET /problems/{slug}`), one status and one title in sentence case. A client branches on
//! `type`; `title` is for people and never varies for a kind; `detail` names the culprit.
use axum::http::StatusCode;

/// One kind of problem.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Kind {
    /// The last segment of its `type` URI.
    pub slug: &'static str,
    pub status: StatusCode,
    pub title: &'static str,
    /// What it means and what to do, for its page.
    pub about: &'static str,
}

impl Kind {
    /// Its `type` URI: `/problems/{slug}`, relative to the service's address.
    pub fn type_uri(&self) -> String {
        format!("/problems/{}", self.slug)
    }
}

macro_rules! kinds {
    ($($name:ident = $slug:literal, $status:ident, $title:literal, $about:literal;)*) => {
        $(pub const $name: Kind = Kind {
            slug: $slug,
            status: StatusCode::$status,
            title: $title,
            about: $about,
        };)*
        /// Every kind, in status order.
        pub const ALL: &[Kind] = &[$($name),*];
    };
}

kinds! {
    BAD_REQUEST = "bad-request", BAD_REQUEST, "Bad request",
        "The request cannot be read: a path or query parameter, a header or the body's syntax. `field`, `row`, `frame` or `byte` locate it. Fix the request; repeating it unchanged fails again.";
    UNAUTHORIZED = "unauthorized", UNAUTHORIZED, "Unauthorized",
        "No valid credentials: send `Authorization: Bearer TOKEN` or log in for a session. An expired or revoked token is refused the same way.";
    FORBIDDEN = "forbidden", FORBIDDEN, "Forbidden",
        "The credentials are valid but their role may not do this (`x-min-role` of the operation in the OpenAPI document), or the two-person rule forbids it to this user, or the request came from another origin.";
    NOT_FOUND = "not-found", NOT_FOUND, "Not found",
        "No such object, or no such route. The detail names what was looked for.";
    METHOD_NOT_ALLOWED = "method-not-allowed", METHOD_NOT_ALLOWED, "Method not allowed",
        "The route exists but not with this method; `Allow` lists those it has.";
    NOT_ACCEPTABLE = "not-acceptable", NOT_ACCEPTABLE, "Not acceptable",
        "None of the media types in `Accept` can be given for this resource.";
    REQUEST_TIMEOUT = "request-timeout", REQUEST_TIMEOUT, "Request timeout",
        "The request took longer than the service's request timeout. Nothing was applied unless a later read shows it.";
    CONFLICT = "conflict", CONFLICT, "Conflict",
        "The request contradicts the object's state: a duplicate (the existing object's id is in `existing_id`), a package not in the state the action needs, a run not yet finished.";
    TOO_LARGE = "too-large", PAYLOAD_TOO_LARGE, "Payload too large",
        "The body exceeds the route's limit, named in the detail. Split the upload.";
    URI_TOO_LONG = "uri-too-long", URI_TOO_LONG, "URI too long",
        "The request's URI is longer than the service reads.";
    UNSUPPORTED = "unsupported-media-type", UNSUPPORTED_MEDIA_TYPE, "Unsupported media type",
        "The body's `Content-Type` is not one the route reads (the detail lists those it does).";
    UNPROCESSABLE = "unprocessable", UNPROCESSABLE_ENTITY, "Unprocessable content",
        "The request can be read but a value breaks a rule: out of range, unknown, inconsistent with another. `field`, `row`, `frame` or `byte` locate it; `reasons` lists each when there are several.";
    TOO_MANY = "too-many-requests", TOO_MANY_REQUESTS, "Too many requests",
        "Too many attempts (logins) or too much work queued (runs). Retry after `Retry-After` seconds.";
    HEADERS_TOO_LARGE = "headers-too-large", REQUEST_HEADER_FIELDS_TOO_LARGE, "Request header fields too large",
        "The request's headers are larger than the service reads.";
    INTERNAL = "internal", INTERNAL_SERVER_ERROR, "Internal error",
        "A fault of the service. It is logged with the request id (`X-Request-Id`); the answer says nothing more. Nothing was applied.";
    NOT_IMPLEMENTED = "not-implemented", NOT_IMPLEMENTED, "Not implemented",
        "The service has no such method: not one of GET, HEAD, POST, PUT, PATCH, DELETE or OPTIONS.";
    UNAVAILABLE = "unavailable", SERVICE_UNAVAILABLE, "Service unavailable",
        "A resource the request needs is not there now (the TNC, a station's link). Retry after `Retry-After` seconds.";
    BUSY = "busy", SERVICE_UNAVAILABLE, "Service busy",
        "The database's write lock could not be had within the busy timeout. Nothing was applied; retry after `Retry-After` seconds.";
    NOT_READY = "not-ready", SERVICE_UNAVAILABLE, "Not ready",
        "The instance cannot serve yet: the database does not answer, a migration is missing, or no worker showed life. `reasons` lists each.";
    GATEWAY_TIMEOUT = "gateway-timeout", GATEWAY_TIMEOUT, "Gateway timeout",
        "An outside service (a TLE feed, a webhook receiver) did not answer in time.";
}

/// The kind for a bare status (an answer no handler of ours wrote: a rejection by axum or a
/// layer): the first kind with that status, `None` for a status no kind has.
pub fn for_status(status: StatusCode) -> Option<Kind> {
    ALL.iter().copied().find(|k| k.status == status)
}

/// The kind named by `slug`.
pub fn by_slug(slug: &str) -> Option<Kind> {
    ALL.iter().copied().find(|k| k.slug == slug)
}

/// `reason` (a status's canonical phrase, "Method Not Allowed") in the kinds' sentence case
/// ("Method not allowed"), for a status no kind has.
pub fn sentence_case(reason: &str) -> String {
    let mut out = String::with_capacity(reason.len());
    for (i, word) in reason.split(' ').enumerate() {
        if i > 0 {
            out.push(' ');
        }
        // Initialisms stay as they are (URI, HTTP).
        if i == 0 || word.chars().all(|c| c.is_ascii_uppercase()) {
            out.push_str(word);
        } else {
            out.push_str(&word.to_lowercase());
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One slug, one title per kind; every title in sentence case; every status an error.
    #[test]
    fn kinds_are_distinct_and_titled_alike() {
        let mut slugs: Vec<_> = ALL.iter().map(|k| k.slug).collect();
        slugs.sort_unstable();
        slugs.dedup();
        assert_eq!(slugs.len(), ALL.len(), "a slug used twice");
        let mut titles: Vec<_> = ALL.iter().map(|k| k.title).collect();
        titles.sort_unstable();
        titles.dedup();
        assert_eq!(titles.len(), ALL.len(), "a title used twice");
        for k in ALL {
            assert_eq!(k.title, sentence_case(k.title), "{}", k.slug);
            assert!(k.status.as_u16() >= 400, "{}", k.slug);
            assert!(
                k.slug.chars().all(|c| c.is_ascii_lowercase() || c == '-'),
                "{}",
                k.slug
            );
            assert_eq!(by_slug(k.slug), Some(*k));
            assert!(k.about.len() > 40, "{} says too little", k.slug);
        }
        assert_eq!(
            for_status(StatusCode::SERVICE_UNAVAILABLE),
            Some(UNAVAILABLE)
        );
        assert_eq!(for_status(StatusCode::IM_A_TEAPOT), None);
        assert_eq!(sentence_case("Method Not Allowed"), "Method not allowed");
        assert_eq!(sentence_case("URI Too Long"), "URI too long");
    }

    /// docs/api.md lists every kind with its status and title, so a client's author finds
    /// each `type` the service sends.
    #[test]
    fn docs_list_every_kind() {
        let doc = include_str!("../../../docs/api.md");
        for k in ALL {
            let row = format!(
                "| `{}` | {} | {} |",
                k.type_uri(),
                k.status.as_u16(),
                k.title
            );
            assert!(doc.contains(&row), "docs/api.md lacks {row}");
        }
    }
}
