//! Limits that hold whatever a client sends: the client's address, login throttling, the
//! same-origin rule for cookie-authenticated writes (CSRF), and the security headers.
use crate::db::{self, Pool};
use crate::http::error::ApiError;
use axum::extract::{ConnectInfo, FromRequestParts, Request};
use axum::http::request::Parts;
use axum::http::{header, HeaderMap, HeaderValue, Method};
use axum::middleware::Next;
use axum::response::Response;
use std::net::{IpAddr, Ipv4Addr, SocketAddr};
use std::time::Duration;

/// Failed logins (or enrolments) one client may make per window before it is refused 429.
pub const LOGIN_FAILURES_PER_WINDOW: u32 = 5;
/// The login throttle's window.
pub const LOGIN_WINDOW: Duration = Duration::from_secs(60);

/// The API's Content-Security-Policy: an answer of the API is data, never a page: nothing in
/// it may run, load or be framed.
pub const API_CSP: &str = "default-src 'none'; frame-ancestors 'none'; sandbox";
/// The dashboard's: its own script, style and pictures only, no inline script, never framed.
pub const DASHBOARD_CSP: &str = "default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self' data:; connect-src 'self'; form-action 'self'; base-uri 'none'; frame-ancestors 'none'";

/// The client's IP address (the TCP peer; `0.0.0.0` when the service runs without one, as in
/// router-level tests).
pub struct ClientAddr(pub IpAddr);

impl<S: Send + Sync> FromRequestParts<S> for ClientAddr {
    type Rejection = std::convert::Infallible;
    async fn from_request_parts(parts: &mut Parts, _: &S) -> Result<Self, Self::Rejection> {
        let ip = parts
            .extensions
            .get::<ConnectInfo<SocketAddr>>()
            .map_or(IpAddr::V4(Ipv4Addr::UNSPECIFIED), |c| c.0.ip());
        Ok(ClientAddr(ip))
    }
}

/// An attempt reserved by [`check_login`]: counted until it is given back on success.
pub struct LoginAttempt {
    ip: IpAddr,
    window_start: String,
}

impl LoginAttempt {
    /// The credentials were right: the attempt does not count against the client. A database
    /// error is logged, not answered (the client is in).
    pub async fn succeeded(self, pool: &Pool) {
        let client = self.ip.to_string();
        if let Err(e) = db::users::release_login_attempt(pool, &client, &self.window_start).await {
            tracing::warn!("giving back a login attempt of {client}: {e}");
        }
    }
}

/// Reserves an attempt of `ip` before any credential is looked at, and refuses it with 429 and
/// `Retry-After` when it is past [`LOGIN_FAILURES_PER_WINDOW`] in the current window. Counted
/// first and in one statement (`db::users::reserve_login_attempt`), so that concurrent attempts
/// cannot all pass a check made before any of them is counted; a success gives its attempt back
/// ([`LoginAttempt::succeeded`]). The counts are in the database: every instance sees them.
pub async fn check_login(pool: &Pool, ip: IpAddr) -> Result<LoginAttempt, ApiError> {
    let now = chrono::Utc::now();
    let window = chrono::Duration::from_std(LOGIN_WINDOW).unwrap_or_default();
    let (at, since) = (
        estimator::time::format_utc(&now),
        estimator::time::format_utc(&(now - window)),
    );
    let (start, n) = db::users::reserve_login_attempt(pool, &ip.to_string(), &at, &since).await?;
    if n > i64::from(LOGIN_FAILURES_PER_WINDOW) {
        let elapsed = estimator::time::parse_utc(&start)
            .ok()
            .and_then(|s| (now - s).to_std().ok())
            .unwrap_or(Duration::ZERO);
        let wait = LOGIN_WINDOW.saturating_sub(elapsed).as_secs() + 1;
        return Err(ApiError::too_many(
            format!(
                "more than {LOGIN_FAILURES_PER_WINDOW} attempts from {ip} within {} s; retry in {wait} s",
                LOGIN_WINDOW.as_secs()
            ),
            wait,
        ));
    }
    Ok(LoginAttempt {
        ip,
        window_start: start,
    })
}

/// A failed attempt of `ip`: it was counted when [`check_login`] reserved it, so this only
/// logs it (at most the limit per client and window reach here; the refused ones do not).
pub async fn login_failed(_pool: &Pool, ip: IpAddr) {
    tracing::info!("a failed login or enrolment from {ip}");
}

/// Whether the method changes something (and so needs CSRF protection).
pub fn is_unsafe(method: &Method) -> bool {
    !matches!(*method, Method::GET | Method::HEAD | Method::OPTIONS)
}

/// The same-origin rule for a cookie-authenticated write: the browser's `Origin` must be this
/// service's own (scheme-less comparison of host and port with `Host`), or `Sec-Fetch-Site`
/// must say `same-origin`. A bearer token is not sent by browsers on their own, so bearer
/// requests are not subject to it.
pub fn check_same_origin(method: &Method, headers: &HeaderMap) -> Result<(), ApiError> {
    if !is_unsafe(method) {
        return Ok(());
    }
    let text = |name: header::HeaderName| headers.get(name).and_then(|v| v.to_str().ok());
    if text(header::HeaderName::from_static("sec-fetch-site")) == Some("same-origin") {
        return Ok(());
    }
    let host = text(header::HOST).unwrap_or("");
    match text(header::ORIGIN) {
        Some(origin) => {
            let authority = origin
                .strip_prefix("http://")
                .or_else(|| origin.strip_prefix("https://"))
                .unwrap_or("");
            if !host.is_empty() && authority.eq_ignore_ascii_case(host) {
                Ok(())
            } else {
                Err(ApiError::forbidden(format!(
                    "a cookie-authenticated {method} must come from this service's own pages: Origin `{origin}` is not `{host}`"
                )))
            }
        }
        None => Err(ApiError::forbidden(format!(
            "a cookie-authenticated {method} needs an Origin header (or Sec-Fetch-Site: same-origin); scripts use `Authorization: Bearer TOKEN`"
        ))),
    }
}

/// Sets the Content-Security-Policy: the dashboard's on its own pages, the API's (nothing may
/// run) on everything else, so that an answer opened as a page runs nothing. Also `nosniff`
/// and no referrer.
pub async fn security_headers(request: Request, next: Next) -> Response {
    let path = request.uri().path();
    let csp = if matches!(path, "/" | "/app.js" | "/style.css") {
        DASHBOARD_CSP
    } else if path.starts_with("/api/v1/docs") {
        // Swagger UI runs its own bundled script and style inline.
        "default-src 'self'; script-src 'self' 'unsafe-inline'; style-src 'self' 'unsafe-inline'; img-src 'self' data:; frame-ancestors 'none'"
    } else {
        API_CSP
    };
    let mut response = next.run(request).await;
    let headers = response.headers_mut();
    headers.insert(
        header::CONTENT_SECURITY_POLICY,
        HeaderValue::from_static(csp),
    );
    headers.insert(
        header::X_CONTENT_TYPE_OPTIONS,
        HeaderValue::from_static("nosniff"),
    );
    headers.insert(header::X_FRAME_OPTIONS, HeaderValue::from_static("DENY"));
    headers.insert(
        header::REFERRER_POLICY,
        HeaderValue::from_static("no-referrer"),
    );
    response
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_origin_rule() {
        let h = |pairs: &[(&str, &str)]| {
            let mut m = HeaderMap::new();
            for (k, v) in pairs {
                m.insert(
                    header::HeaderName::from_bytes(k.as_bytes()).unwrap(),
                    v.parse().unwrap(),
                );
            }
            m
        };
        let post = Method::POST;
        let host = ("host", "127.0.0.1:8080");
        assert!(check_same_origin(&post, &h(&[host, ("origin", "http://127.0.0.1:8080")])).is_ok());
        // Each refusal is a 403 saying why: the other Origin, or none at all.
        let refused = |headers: HeaderMap| {
            let e = check_same_origin(&post, &headers).expect_err("refused");
            assert_eq!(e.status_code, 403, "{}", e.detail);
            e.detail.clone()
        };
        let other = refused(h(&[host, ("origin", "http://127.0.0.1:3000")]));
        assert!(
            other.contains("Origin `http://127.0.0.1:3000` is not `127.0.0.1:8080`"),
            "{other}"
        );
        let null = refused(h(&[host, ("origin", "null")]));
        assert!(null.contains("Origin `null` is not"), "{null}");
        assert!(refused(h(&[host])).contains("needs an Origin header"));
        assert!(check_same_origin(&post, &h(&[host, ("sec-fetch-site", "same-origin")])).is_ok());
        let cross = refused(h(&[host, ("sec-fetch-site", "cross-site")]));
        assert!(cross.contains("needs an Origin header"), "{cross}");
        assert!(check_same_origin(&Method::GET, &h(&[host])).is_ok());
    }

    #[tokio::test]
    async fn throttle_refuses_after_the_failures_and_forgets_other_clients() {
        let dir = tempfile::tempdir().unwrap();
        let pool = db::open(dir.path().join("t.db").to_str().unwrap())
            .await
            .unwrap();
        let (a, b) = ("10.0.0.1".parse().unwrap(), "10.0.0.2".parse().unwrap());
        // Successes are given back: any number of them leaves the client its attempts.
        for _ in 0..2 * LOGIN_FAILURES_PER_WINDOW {
            check_login(&pool, a).await.unwrap().succeeded(&pool).await;
        }
        for _ in 0..LOGIN_FAILURES_PER_WINDOW {
            assert!(check_login(&pool, a).await.is_ok());
            login_failed(&pool, a).await;
        }
        let e = check_login(&pool, a).await.err().unwrap();
        assert_eq!(e.status.as_u16(), 429);
        assert!(e.retry_after_s.unwrap() <= LOGIN_WINDOW.as_secs() + 1);
        assert!(check_login(&pool, b).await.is_ok());
    }

    /// Fifty attempts at once from one client: exactly the limit get through to the
    /// credentials. (Checked before counted, as before, more got through.)
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn concurrent_attempts_never_pass_the_limit() {
        let dir = tempfile::tempdir().unwrap();
        let pool = db::open(dir.path().join("t.db").to_str().unwrap())
            .await
            .unwrap();
        let ip: IpAddr = "10.0.0.3".parse().unwrap();
        let mut all = Vec::new();
        for _ in 0..50 {
            let pool = pool.clone();
            all.push(tokio::spawn(
                async move { check_login(&pool, ip).await.is_ok() },
            ));
        }
        let mut passed = 0;
        for h in all {
            passed += usize::from(h.await.unwrap());
        }
        assert_eq!(passed, LOGIN_FAILURES_PER_WINDOW as usize);
    }
}
