//! The rendered plots of finished runs, kept in memory with a bound on their total size and
//! least-recently-used eviction.
//!
//! In memory rather than in a table: the window and the size are the caller's (`from_s`,
//! `to_s`, `width`, `height`), so a table would grow with every zoom a viewer makes, and each
//! first render would take SQLite's one write lock from a read request. Rendering is
//! deterministic, so what a restart loses costs one render per plot; a finished run never
//! changes, so an entry is never stale.
//!
//! Drawing takes a core for up to a second, so the cache also bounds it: at most
//! `render_permits` plots are drawn at once (the others wait their turn), and one plot, window
//! and size is drawn once at a time: requests for it while it is drawn wait for that render and
//! take its result. A render runs in a task of its own, so a client that goes away neither
//! cancels it (the others still get it) nor frees its permit before the work is done.
use crate::http::error::ApiError;
use crate::plots::PlotName;
use std::collections::HashMap;
use std::future::Future;
use std::sync::{Arc, Mutex};
use tokio::sync::{watch, Semaphore};

/// Default bound on the cached SVG bytes (a 900×420 plot of a one-hour pass is ≈ 100–300 KB).
pub const DEFAULT_MAX_BYTES: usize = 64 * 1024 * 1024;

/// One plot of one run: the run (its id and a hash of its `finished_at`, since a run id can
/// be reused once the highest run is deleted), name, window (f64 bits) and size.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Key {
    pub run_id: i64,
    pub finished_at: u64,
    pub name: PlotName,
    pub from_s: Option<u64>,
    pub to_s: Option<u64>,
    pub size: (u32, u32),
}

impl Key {
    pub fn new(
        run_id: i64,
        finished_at: &str,
        name: PlotName,
        window: (Option<f64>, Option<f64>),
        size: (u32, u32),
    ) -> Key {
        use std::hash::{Hash, Hasher};
        let mut h = std::collections::hash_map::DefaultHasher::new();
        finished_at.hash(&mut h);
        Key {
            run_id,
            finished_at: h.finish(),
            name,
            from_s: window.0.map(f64::to_bits),
            to_s: window.1.map(f64::to_bits),
            size,
        }
    }
}

/// A render's outcome, as every request that waited for it receives it.
pub type Rendered = Result<Arc<String>, ApiError>;

#[derive(Default)]
struct Inner {
    entries: HashMap<Key, (Arc<String>, u64)>,
    bytes: usize,
    tick: u64,
    /// The renders in progress: their outcome, once there is one.
    drawing: HashMap<Key, watch::Receiver<Option<Rendered>>>,
}

impl Inner {
    fn lookup(&mut self, key: &Key) -> Option<Arc<String>> {
        self.tick += 1;
        let tick = self.tick;
        self.entries.get_mut(key).map(|(svg, used)| {
            *used = tick;
            svg.clone()
        })
    }
}

/// The cache; cheap to share (`Arc` inside).
#[derive(Clone)]
pub struct PlotCache {
    inner: Arc<Mutex<Inner>>,
    max_bytes: usize,
    /// Plots that may be drawn at once.
    permits: Arc<Semaphore>,
}

impl Default for PlotCache {
    fn default() -> Self {
        Self::new(DEFAULT_MAX_BYTES, crate::config::DEFAULT_RENDER_PERMITS)
    }
}

/// Ends a render's entry in `drawing` however its task ends (a panic included), so that the
/// next request for the plot draws it anew rather than waiting on nothing.
struct Drawn {
    cache: PlotCache,
    key: Key,
}

impl Drop for Drawn {
    fn drop(&mut self) {
        let mut g = self.cache.inner.lock().unwrap_or_else(|e| e.into_inner());
        g.drawing.remove(&self.key);
    }
}

impl PlotCache {
    pub fn new(max_bytes: usize, render_permits: usize) -> Self {
        Self {
            inner: Arc::default(),
            max_bytes,
            permits: Arc::new(Semaphore::new(render_permits.max(1))),
        }
    }

    /// The cached SVG, marked as just used.
    pub fn get(&self, key: &Key) -> Option<Arc<String>> {
        self.inner
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .lookup(key)
    }

    /// The plot of `key`: cached, or the outcome of the render of it in progress, or drawn now
    /// by `render` with a permit, in a task of its own (see the module's comment). A drawn
    /// plot is kept; an error is not (the next request tries again).
    pub async fn get_or_render<F>(&self, key: Key, render: F) -> Rendered
    where
        F: Future<Output = Rendered> + Send + 'static,
    {
        let mut outcome = {
            let mut g = self.inner.lock().unwrap_or_else(|e| e.into_inner());
            if let Some(svg) = g.lookup(&key) {
                return Ok(svg);
            }
            match g.drawing.get(&key) {
                Some(outcome) => outcome.clone(),
                None => {
                    let (tx, rx) = watch::channel(None);
                    g.drawing.insert(key, rx.clone());
                    let drawn = Drawn {
                        cache: self.clone(),
                        key,
                    };
                    tokio::spawn(async move {
                        let result = match drawn.cache.permits.clone().acquire_owned().await {
                            Ok(_permit) => render.await,
                            Err(_) => Err(ApiError::internal("the render permits are closed")),
                        };
                        if let Ok(svg) = &result {
                            drawn.cache.put(key, svg.clone());
                        }
                        // Cached first, then out of `drawing`: a request in between finds it.
                        drop(drawn);
                        let _ = tx.send(Some(result));
                    });
                    rx
                }
            }
        };
        let waited = outcome.wait_for(Option::is_some).await;
        match waited.as_deref() {
            Ok(Some(result)) => result.clone(),
            _ => Err(ApiError::internal(
                "the plot's render ended without a result",
            )),
        }
    }

    /// Keeps `svg`, evicting the least recently used entries until the total fits (an SVG
    /// larger than the whole bound is not kept).
    pub fn put(&self, key: Key, svg: Arc<String>) {
        if svg.len() > self.max_bytes {
            return;
        }
        let mut g = self.inner.lock().unwrap_or_else(|e| e.into_inner());
        g.tick += 1;
        let tick = g.tick;
        if let Some((old, _)) = g.entries.insert(key, (svg.clone(), tick)) {
            g.bytes -= old.len();
        }
        g.bytes += svg.len();
        while g.bytes > self.max_bytes {
            // O(entries) per eviction: entries are few (bytes / ~100 KB).
            let Some(oldest) = g
                .entries
                .iter()
                .min_by_key(|(_, (_, t))| *t)
                .map(|(k, _)| *k)
            else {
                break;
            };
            if let Some((old, _)) = g.entries.remove(&oldest) {
                g.bytes -= old.len();
            }
        }
    }

    /// Cached entries and their bytes.
    pub fn usage(&self) -> (usize, usize) {
        let g = self.inner.lock().unwrap_or_else(|e| e.into_inner());
        (g.entries.len(), g.bytes)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn evicts_the_least_recently_used_past_the_bound() {
        let c = PlotCache::new(10, 1);
        let k = |id| {
            Key::new(
                id,
                "2024-01-01T00:00:00Z",
                PlotName::Quaternion,
                (None, None),
                (900, 420),
            )
        };
        c.put(k(1), Arc::new("aaaa".into()));
        c.put(k(2), Arc::new("bbbb".into()));
        assert!(c.get(&k(1)).is_some()); // 1 is now the most recent
        c.put(k(3), Arc::new("cccc".into()));
        assert!(c.get(&k(2)).is_none());
        assert!(c.get(&k(1)).is_some() && c.get(&k(3)).is_some());
        assert_eq!(c.usage(), (2, 8));
        c.put(k(4), Arc::new("x".repeat(11)));
        assert_eq!(c.usage(), (2, 8));
    }

    fn key(id: i64) -> Key {
        Key::new(
            id,
            "2024-01-01T00:00:00Z",
            PlotName::Residuals,
            (None, None),
            (900, 420),
        )
    }

    /// Counts the renders begun and the most at once; each takes `ms`.
    #[derive(Clone, Default)]
    struct Probe {
        begun: Arc<std::sync::atomic::AtomicUsize>,
        now: Arc<std::sync::atomic::AtomicUsize>,
        most: Arc<std::sync::atomic::AtomicUsize>,
    }

    impl Probe {
        fn render(&self, ms: u64) -> impl Future<Output = Rendered> + Send + 'static {
            use std::sync::atomic::Ordering::SeqCst;
            let p = self.clone();
            async move {
                p.begun.fetch_add(1, SeqCst);
                let now = p.now.fetch_add(1, SeqCst) + 1;
                p.most.fetch_max(now, SeqCst);
                tokio::time::sleep(std::time::Duration::from_millis(ms)).await;
                p.now.fetch_sub(1, SeqCst);
                Ok(Arc::new("<svg/>".to_string()))
            }
        }
    }

    /// Twelve requests at once for one plot not yet drawn: one render, and all get it.
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn one_render_per_key_the_others_take_its_result() {
        let c = PlotCache::new(1 << 20, 2);
        let p = Probe::default();
        let mut all = Vec::new();
        for _ in 0..12 {
            let (c, r) = (c.clone(), p.render(200));
            all.push(tokio::spawn(
                async move { c.get_or_render(key(1), r).await },
            ));
        }
        let mut got = Vec::new();
        for h in all {
            got.push(h.await.unwrap().unwrap());
        }
        assert_eq!(p.begun.load(std::sync::atomic::Ordering::SeqCst), 1);
        assert!(got.iter().all(|g| Arc::ptr_eq(g, &got[0])));
        // Now cached: no render.
        c.get_or_render(key(1), p.render(0)).await.unwrap();
        assert_eq!(p.begun.load(std::sync::atomic::Ordering::SeqCst), 1);
    }

    /// Distinct plots wait for a permit: never more than `render_permits` drawn at once; a
    /// caller that goes away does not cancel its render, which is kept.
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn renders_are_bounded_and_outlive_their_caller() {
        use std::sync::atomic::Ordering::SeqCst;
        let c = PlotCache::new(1 << 20, 2);
        let p = Probe::default();
        let mut all = Vec::new();
        for id in 0..6 {
            let (c, r) = (c.clone(), p.render(50));
            all.push(tokio::spawn(
                async move { c.get_or_render(key(id), r).await },
            ));
        }
        for h in all {
            h.await.unwrap().unwrap();
        }
        assert_eq!(p.begun.load(SeqCst), 6);
        assert_eq!(p.most.load(SeqCst), 2, "at most two at once");
        let (c2, r) = (c.clone(), p.render(100));
        let abandoned = tokio::spawn(async move { c2.get_or_render(key(99), r).await });
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(10);
        while p.begun.load(SeqCst) < 7 {
            assert!(
                std::time::Instant::now() < deadline,
                "the render never began"
            );
            tokio::task::yield_now().await;
        }
        abandoned.abort();
        while c.get(&key(99)).is_none() {
            assert!(
                std::time::Instant::now() < deadline,
                "the render was cancelled"
            );
            tokio::time::sleep(std::time::Duration::from_millis(10)).await;
        }
        assert_eq!(p.begun.load(SeqCst), 7);
    }
}
