//! Bodies of finished runs kept ready to send: serialised once, and compressed once per
//! encoding (gzip, br), under the run's strong `ETag`.
//!
//! `GET /runs/{id}/series` (2–3 MB of JSON for a one-hour pass) was cut from the stored
//! document and compressed by the compression layer on every request: 68 requests/s at p99
//! 931 ms with 50 clients (issue 24), almost all of it compression. A finished run never
//! changes (`etag.rs`), so its tag names its bytes: the first request builds the body, the
//! first that accepts gzip (or br) compresses it, and every later one sends those bytes with
//! `Content-Encoding` set, which the compression layer passes through untouched.
//!
//! Each step is done once at a time: requests for a body (or an encoding) that is being built
//! wait for it rather than doing it again (a `OnceCell` per step; when the one building it
//! goes away, the next waiter takes over). Bounded by the total of the bytes kept, least
//! recently used out; what a restart loses costs one build.
use crate::http::error::ApiError;
use axum::body::Bytes;
use axum::http::{header, HeaderMap, HeaderValue};
use axum::response::{IntoResponse, Response};
use std::collections::HashMap;
use std::io::Write;
use std::sync::{Arc, Mutex};
use tokio::sync::OnceCell;

/// Default bound on the bytes kept (a one-hour pass's series: ≈ 2.6 MB of JSON, ≈ 1 MB gzip,
/// ≈ 0.6 MB br; its CSV about as much).
pub const DEFAULT_MAX_BYTES: usize = 96 * 1024 * 1024;

/// A body as built: its bytes and the headers that describe it.
pub struct Body {
    pub bytes: Bytes,
    pub content_type: &'static str,
    pub disposition: Option<String>,
}

/// The content codings kept, besides the body itself.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Coding {
    Identity,
    Gzip,
    Br,
}

impl Coding {
    fn header(self) -> Option<&'static str> {
        match self {
            Coding::Identity => None,
            Coding::Gzip => Some("gzip"),
            Coding::Br => Some("br"),
        }
    }

    /// The coding to answer with: br or gzip as the client accepts them (by their `q`; br on
    /// a tie, as it is smaller), otherwise the body as it is (RFC 9110 §12.5.3).
    pub fn negotiate(headers: &HeaderMap) -> Coding {
        let (mut gzip, mut br, mut any) = (None, None, None);
        for v in headers.get_all(header::ACCEPT_ENCODING) {
            let Ok(v) = v.to_str() else { continue };
            for item in v.split(',') {
                let mut parts = item.split(';');
                let name = parts.next().unwrap_or("").trim().to_ascii_lowercase();
                let q = parts
                    .filter_map(|p| p.trim().strip_prefix("q="))
                    .find_map(|q| q.trim().parse::<f32>().ok())
                    .unwrap_or(1.0);
                match name.as_str() {
                    "gzip" | "x-gzip" => gzip = Some(q),
                    "br" => br = Some(q),
                    "*" => any = Some(q),
                    _ => {}
                }
            }
        }
        let (gzip, br) = (gzip.or(any).unwrap_or(0.0), br.or(any).unwrap_or(0.0));
        if br > 0.0 && br >= gzip {
            Coding::Br
        } else if gzip > 0.0 {
            Coding::Gzip
        } else {
            Coding::Identity
        }
    }
}

/// One body and its encodings, each built once.
#[derive(Default)]
struct Entry {
    body: OnceCell<Arc<Body>>,
    gzip: OnceCell<Bytes>,
    br: OnceCell<Bytes>,
}

#[derive(Default)]
struct Inner {
    /// Tag → entry and the tick of its last use.
    map: HashMap<String, (Arc<Entry>, u64)>,
    /// The bytes each tag's entry holds (what `bytes` adds up).
    sizes: HashMap<String, usize>,
    bytes: usize,
    tick: u64,
}

/// The cache (cheap to clone: one shared map).
#[derive(Clone)]
pub struct BodyCache {
    inner: Arc<Mutex<Inner>>,
    max_bytes: usize,
}

impl Default for BodyCache {
    fn default() -> Self {
        BodyCache::new(DEFAULT_MAX_BYTES)
    }
}

impl BodyCache {
    pub fn new(max_bytes: usize) -> Self {
        BodyCache {
            inner: Arc::default(),
            max_bytes,
        }
    }

    fn entry(&self, tag: &str) -> Arc<Entry> {
        let mut g = self.inner.lock().unwrap_or_else(|e| e.into_inner());
        g.tick += 1;
        let tick = g.tick;
        let e = g
            .map
            .entry(tag.to_string())
            .or_insert_with(|| (Arc::default(), tick));
        e.1 = tick;
        e.0.clone()
    }

    /// Counts `n` more bytes under `tag` and evicts the least recently used entries (never
    /// `tag` itself) until the total is within the bound.
    fn account(&self, tag: &str, n: usize) {
        let mut g = self.inner.lock().unwrap_or_else(|e| e.into_inner());
        if !g.map.contains_key(tag) {
            return; // evicted meanwhile: its bytes are not kept
        }
        *g.sizes.entry(tag.to_string()).or_default() += n;
        g.bytes += n;
        while g.bytes > self.max_bytes {
            let oldest = g
                .map
                .iter()
                .filter(|(k, _)| k.as_str() != tag)
                .min_by_key(|(_, (_, t))| *t)
                .map(|(k, _)| k.clone());
            let Some(k) = oldest else { break };
            g.map.remove(&k);
            let freed = g.sizes.remove(&k).unwrap_or(0);
            g.bytes -= freed;
        }
    }

    fn forget(&self, tag: &str) {
        let mut g = self.inner.lock().unwrap_or_else(|e| e.into_inner());
        g.map.remove(tag);
        let freed = g.sizes.remove(tag).unwrap_or(0);
        g.bytes -= freed;
    }

    /// The total of the bytes kept.
    pub fn bytes(&self) -> usize {
        self.inner.lock().unwrap_or_else(|e| e.into_inner()).bytes
    }

    /// The answer for `tag` in the coding the request accepts, building the body with `build`
    /// (once) and its encoding (once) when they are not kept yet. The answer carries its
    /// `ETag`, `Vary: Accept-Encoding` and, when compressed, `Content-Encoding`. An error of
    /// `build` is answered and nothing is kept.
    pub async fn respond<F, Fut>(
        &self,
        tag: &str,
        headers: &HeaderMap,
        build: F,
    ) -> Result<Response, ApiError>
    where
        F: FnOnce() -> Fut,
        Fut: std::future::Future<Output = Result<Body, ApiError>>,
    {
        let entry = self.entry(tag);
        let mut built = false;
        let body = entry
            .body
            .get_or_try_init(|| async {
                built = true;
                build().await.map(Arc::new)
            })
            .await;
        let body = match body {
            Ok(b) => b.clone(),
            Err(e) => {
                self.forget(tag);
                return Err(e);
            }
        };
        if built {
            self.account(tag, body.bytes.len());
        }
        let coding = Coding::negotiate(headers);
        let bytes = match coding {
            Coding::Identity => body.bytes.clone(),
            Coding::Gzip | Coding::Br => {
                let cell = if coding == Coding::Gzip {
                    &entry.gzip
                } else {
                    &entry.br
                };
                let mut made = false;
                let out = cell
                    .get_or_try_init(|| async {
                        made = true;
                        let raw = body.bytes.clone();
                        tokio::task::spawn_blocking(move || compress(coding, &raw))
                            .await
                            .map_err(|e| ApiError::internal(format!("compression: {e}")))?
                    })
                    .await?
                    .clone();
                if made {
                    self.account(tag, out.len());
                }
                out
            }
        };
        let mut res = bytes.into_response();
        let h = res.headers_mut();
        h.insert(
            header::CONTENT_TYPE,
            HeaderValue::from_static(body.content_type),
        );
        if let Some(d) = body.disposition.as_deref().and_then(|d| d.parse().ok()) {
            h.insert(header::CONTENT_DISPOSITION, d);
        }
        if let Some(c) = coding.header() {
            h.insert(header::CONTENT_ENCODING, HeaderValue::from_static(c));
        }
        h.insert(header::VARY, HeaderValue::from_static("accept-encoding"));
        if let Ok(t) = HeaderValue::from_str(tag) {
            h.insert(header::ETAG, t);
        }
        Ok(res)
    }
}

/// `raw` in `coding`: gzip at level 6, br at quality 5 (done once a run, so a better ratio
/// than the layer's fastest level pays; both well under a second for a one-hour pass).
fn compress(coding: Coding, raw: &[u8]) -> Result<Bytes, ApiError> {
    let fail = |e: std::io::Error| ApiError::internal(format!("compression: {e}"));
    let out = match coding {
        Coding::Identity => raw.to_vec(),
        Coding::Gzip => {
            let mut e = flate2::write::GzEncoder::new(
                Vec::with_capacity(raw.len() / 3),
                flate2::Compression::new(6),
            );
            e.write_all(raw).map_err(fail)?;
            e.finish().map_err(fail)?
        }
        Coding::Br => {
            let params = brotli::enc::BrotliEncoderParams {
                quality: 5,
                lgwin: 22,
                ..Default::default()
            };
            let mut out = Vec::with_capacity(raw.len() / 4);
            brotli::BrotliCompress(&mut &raw[..], &mut out, &params).map_err(fail)?;
            out
        }
    };
    Ok(Bytes::from(out))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Read;

    fn accept(v: &str) -> HeaderMap {
        let mut h = HeaderMap::new();
        h.insert(header::ACCEPT_ENCODING, v.parse().unwrap());
        h
    }

    #[test]
    fn negotiates_by_q() {
        assert_eq!(Coding::negotiate(&HeaderMap::new()), Coding::Identity);
        assert_eq!(Coding::negotiate(&accept("gzip, deflate")), Coding::Gzip);
        assert_eq!(Coding::negotiate(&accept("gzip, br")), Coding::Br);
        assert_eq!(Coding::negotiate(&accept("br;q=0.5, gzip")), Coding::Gzip);
        assert_eq!(
            Coding::negotiate(&accept("br;q=0, gzip;q=0")),
            Coding::Identity
        );
        assert_eq!(Coding::negotiate(&accept("*")), Coding::Br);
        assert_eq!(Coding::negotiate(&accept("*;q=0.1, br;q=0")), Coding::Gzip);
        assert_eq!(
            Coding::negotiate(&accept("identity, zstd")),
            Coding::Identity
        );
    }

    #[tokio::test]
    async fn builds_once_compresses_once_and_stays_bounded() {
        let cache = BodyCache::new(3_000);
        let body = "[1.0,2.0,3.0]".repeat(100); // 1300 bytes, compresses well
        let builds = std::sync::atomic::AtomicUsize::new(0);
        let build = || async {
            builds.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
            Ok(Body {
                bytes: Bytes::from(body.clone()),
                content_type: "application/json",
                disposition: None,
            })
        };
        for _ in 0..3 {
            let r = cache
                .respond("\"a\"", &accept("gzip"), build)
                .await
                .unwrap();
            assert_eq!(r.headers()[header::CONTENT_ENCODING], "gzip");
            assert_eq!(r.headers()[header::ETAG], "\"a\"");
            let bytes = axum::body::to_bytes(r.into_body(), usize::MAX)
                .await
                .unwrap();
            let mut text = String::new();
            flate2::read::GzDecoder::new(&bytes[..])
                .read_to_string(&mut text)
                .unwrap();
            assert_eq!(text, body);
        }
        assert_eq!(builds.load(std::sync::atomic::Ordering::SeqCst), 1);
        let kept = cache.bytes();
        assert!(kept > 1300 && kept < 1700, "{kept}");
        let r = cache
            .respond("\"a\"", &HeaderMap::new(), build)
            .await
            .unwrap();
        assert!(r.headers().get(header::CONTENT_ENCODING).is_none());
        assert_eq!(cache.bytes(), kept, "identity is the body itself");
        // Two more bodies: the least recently used one goes.
        cache
            .respond("\"b\"", &HeaderMap::new(), build)
            .await
            .unwrap();
        cache
            .respond("\"c\"", &HeaderMap::new(), build)
            .await
            .unwrap();
        assert!(cache.bytes() <= 3_000, "{}", cache.bytes());
        cache
            .respond("\"a\"", &HeaderMap::new(), build)
            .await
            .unwrap();
        assert_eq!(builds.load(std::sync::atomic::Ordering::SeqCst), 4);
        // A failed build is answered and not kept.
        let err = cache
            .respond("\"d\"", &HeaderMap::new(), || async {
                Err(ApiError::conflict("not yet"))
            })
            .await;
        let err = err.expect_err("the build's own error");
        assert_eq!((err.status_code, err.detail.as_str()), (409, "not yet"));
        assert!(!cache.inner.lock().unwrap().map.contains_key("\"d\""));
    }
}
