//! Serving connections: hyper's HTTP/1 with a timer instead of `axum::serve`, so that no
//! client holds a connection for free (slowloris):
//!
//! - a request's head must arrive within `--header-timeout-s`, counted from when the
//!   connection is ready for one (its opening, or the end of the previous answer), so a
//!   trickled head and a connection kept open without a request are both closed after it;
//! - a connection on which no byte moves either way for `--idle-timeout-s`, while no handler
//!   is at work on it (a body that stops coming, an answer the client does not read), is
//!   closed; a handler computing is bounded by the request timeout instead;
//! - at most `--max-connections` are served at once: one more is answered 503 and closed.
//!
//! The shutdown is `axum::serve`'s graceful one: stop accepting, close idle connections, let
//! the requests in hand finish, and return when every connection has ended. Handlers see the
//! peer as `ConnectInfo<SocketAddr>`, as with `into_make_service_with_connect_info`.
use crate::metrics::Metrics;
use axum::extract::ConnectInfo;
use axum::Router;
use hyper::body::{Bytes, Frame, Incoming, SizeHint};
use hyper::service::Service as _;
use hyper_util::rt::{TokioIo, TokioTimer};
use hyper_util::service::TowerToHyperService;
use std::pin::Pin;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::task::{Context, Poll};
use std::time::{Duration, Instant};
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::Semaphore;

/// The connection limits (from `Config`).
#[derive(Debug, Clone, Copy)]
pub struct ConnLimits {
    pub header_timeout: Duration,
    pub idle_timeout: Duration,
    pub max_connections: usize,
}

/// What the idle watch of one connection knows: when a byte last moved, and whether a
/// handler is at work (and if so, whether it waits for the request body).
struct Activity {
    opened: Instant,
    /// Milliseconds from `opened` to the last byte read or written (or state change).
    last_ms: AtomicU64,
    working: AtomicBool,
    body_wait: AtomicBool,
}

impl Activity {
    fn new() -> Self {
        Self {
            opened: Instant::now(),
            last_ms: AtomicU64::new(0),
            working: AtomicBool::new(false),
            body_wait: AtomicBool::new(false),
        }
    }

    fn touch(&self) {
        let ms = u64::try_from(self.opened.elapsed().as_millis()).unwrap_or(u64::MAX);
        self.last_ms.store(ms, Ordering::Relaxed);
    }

    /// Whether silence counts now: no handler at work, or the handler waits for the body.
    fn watched(&self) -> bool {
        !self.working.load(Ordering::Relaxed) || self.body_wait.load(Ordering::Relaxed)
    }

    fn set_body_wait(&self, waiting: bool) {
        // The silence is counted from when the wait began, not from the last byte before.
        if self.body_wait.swap(waiting, Ordering::Relaxed) != waiting {
            self.touch();
        }
    }

    /// Resolves once nothing has moved for `idle` while silence counts.
    async fn idle_for(&self, idle: Duration) {
        loop {
            let last = self.opened + Duration::from_millis(self.last_ms.load(Ordering::Relaxed));
            let deadline = last + idle;
            if Instant::now() < deadline {
                tokio::time::sleep_until(deadline.into()).await;
            } else if self.watched() {
                return;
            } else {
                // A handler at work: look again one idle period after now.
                self.touch();
            }
        }
    }
}

/// Marks a handler at work on the connection until dropped (when its answer's head is ready).
struct Working(Arc<Activity>);

impl Working {
    fn new(activity: Arc<Activity>) -> Self {
        activity.working.store(true, Ordering::Relaxed);
        activity.touch();
        Self(activity)
    }
}

impl Drop for Working {
    fn drop(&mut self) {
        self.0.working.store(false, Ordering::Relaxed);
        self.0.touch();
    }
}

/// The TCP stream, noting every byte that moves.
struct Watched {
    stream: TcpStream,
    activity: Arc<Activity>,
}

impl AsyncRead for Watched {
    fn poll_read(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<std::io::Result<()>> {
        let before = buf.filled().len();
        let r = Pin::new(&mut self.stream).poll_read(cx, buf);
        if matches!(r, Poll::Ready(Ok(()))) && buf.filled().len() > before {
            self.activity.touch();
        }
        r
    }
}

impl AsyncWrite for Watched {
    fn poll_write(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<std::io::Result<usize>> {
        let r = Pin::new(&mut self.stream).poll_write(cx, buf);
        if matches!(r, Poll::Ready(Ok(n)) if n > 0) {
            self.activity.touch();
        }
        r
    }

    fn poll_write_vectored(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[std::io::IoSlice<'_>],
    ) -> Poll<std::io::Result<usize>> {
        let r = Pin::new(&mut self.stream).poll_write_vectored(cx, bufs);
        if matches!(r, Poll::Ready(Ok(n)) if n > 0) {
            self.activity.touch();
        }
        r
    }

    fn is_write_vectored(&self) -> bool {
        self.stream.is_write_vectored()
    }

    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.stream).poll_flush(cx)
    }

    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.stream).poll_shutdown(cx)
    }
}

/// The request body, telling the idle watch when the handler waits for it.
struct WatchedBody {
    inner: Incoming,
    activity: Arc<Activity>,
}

impl hyper::body::Body for WatchedBody {
    type Data = Bytes;
    type Error = hyper::Error;

    fn poll_frame(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
    ) -> Poll<Option<Result<Frame<Bytes>, hyper::Error>>> {
        let r = Pin::new(&mut self.inner).poll_frame(cx);
        self.activity.set_body_wait(r.is_pending());
        r
    }

    fn is_end_stream(&self) -> bool {
        self.inner.is_end_stream()
    }

    fn size_hint(&self) -> SizeHint {
        self.inner.size_hint()
    }
}

impl Drop for WatchedBody {
    fn drop(&mut self) {
        self.activity.set_body_wait(false);
    }
}

/// Keeps the open-connections gauge right however the connection's task ends.
struct Open(Arc<Metrics>);

impl Open {
    fn new(metrics: Arc<Metrics>) -> Self {
        metrics.connection_open(1);
        Self(metrics)
    }
}

impl Drop for Open {
    fn drop(&mut self) {
        self.0.connection_open(-1);
    }
}

/// The answer to a connection past the cap, written without waiting (a fresh socket's buffer
/// takes it) before the connection is closed.
const TOO_MANY: &[u8] = b"HTTP/1.1 503 Service Unavailable\r\ncontent-type: application/problem+json\r\nretry-after: 1\r\nconnection: close\r\ncontent-length: 132\r\n\r\n{\"type\":\"/problems/unavailable\",\"title\":\"Service unavailable\",\"status\":503,\"detail\":\"too many connections are open; retry shortly\"}\n";

/// Accept errors that concern one connection only (the next accept may well succeed).
fn is_connection_error(e: &std::io::Error) -> bool {
    use std::io::ErrorKind::*;
    matches!(
        e.kind(),
        ConnectionRefused | ConnectionAborted | ConnectionReset | Interrupted
    )
}

/// Serves `app` on `listener` within `limits` until `shutdown` resolves, then shuts down
/// gracefully (see the module's comment).
pub async fn serve(
    listener: TcpListener,
    app: Router,
    limits: ConnLimits,
    metrics: Arc<Metrics>,
    shutdown: impl std::future::Future<Output = ()>,
) {
    let permits = Arc::new(Semaphore::new(limits.max_connections.max(1)));
    let graceful = hyper_util::server::graceful::GracefulShutdown::new();
    let mut builder = hyper::server::conn::http1::Builder::new();
    builder
        .timer(TokioTimer::new())
        .header_read_timeout(limits.header_timeout)
        .keep_alive(true);
    tokio::pin!(shutdown);
    loop {
        let (stream, peer) = tokio::select! {
            accepted = listener.accept() => match accepted {
                Ok(a) => a,
                Err(e) if is_connection_error(&e) => continue,
                Err(e) => {
                    // Out of file descriptors, say: accepting again at once would spin.
                    tracing::error!("accepting a connection: {e}; retrying in 1 s");
                    tokio::time::sleep(Duration::from_secs(1)).await;
                    continue;
                }
            },
            () = &mut shutdown => break,
        };
        let Ok(permit) = permits.clone().try_acquire_owned() else {
            metrics.connection_refused();
            let _ = stream.try_write(TOO_MANY);
            continue;
        };
        let activity = Arc::new(Activity::new());
        let io = TokioIo::new(Watched {
            stream,
            activity: activity.clone(),
        });
        let router = TowerToHyperService::new(app.clone());
        let watch = activity.clone();
        let service = hyper::service::service_fn(move |req: hyper::Request<Incoming>| {
            let working = Working::new(watch.clone());
            let activity = watch.clone();
            let mut req = req.map(|inner| axum::body::Body::new(WatchedBody { inner, activity }));
            req.extensions_mut().insert(ConnectInfo(peer));
            let answer = router.call(req);
            async move {
                let answer = answer.await;
                drop(working);
                answer
            }
        });
        let conn = graceful.watch(builder.serve_connection(io, service));
        let open = Open::new(metrics.clone());
        let idle = limits.idle_timeout;
        tokio::spawn(async move {
            // The permit and the gauge go with the connection.
            let _held = (permit, &open);
            tokio::select! {
                served = conn => {
                    if let Err(e) = served {
                        tracing::debug!("connection from {peer}: {e}");
                    }
                }
                () = activity.idle_for(idle) => {
                    open.0.connection_idle_closed();
                    tracing::debug!("connection from {peer}: nothing moved for {idle:?}; closed");
                }
            }
        });
    }
    drop(listener);
    graceful.shutdown().await;
}

#[cfg(test)]
mod tests {
    /// The refusal written before any HTTP is parsed is a whole answer: its `content-length`
    /// is its body's, and the body is the problem every other 503 of its kind is.
    #[test]
    fn the_refusal_is_a_well_formed_problem() {
        let text = std::str::from_utf8(super::TOO_MANY).unwrap();
        let (head, body) = text.split_once("\r\n\r\n").unwrap();
        let length: usize = head
            .lines()
            .find_map(|l| l.strip_prefix("content-length: "))
            .unwrap()
            .parse()
            .unwrap();
        assert_eq!(length, body.len());
        let problem: serde_json::Value = serde_json::from_str(body).unwrap();
        let kind = crate::http::problems::UNAVAILABLE;
        assert_eq!(problem["type"], kind.type_uri());
        assert_eq!(problem["title"], kind.title);
        assert_eq!(problem["status"], 503);
    }
}
