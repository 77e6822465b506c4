//! The rendered plots of finished runs, kept in memory with a bound on their total size and
//! least-recently-used eviction.
//!
//! In memory rather than in a table: the window and the size are the caller's (`from_s`,
//! `to_s`, `width`, `height`), so a table would grow with every zoom a viewer makes, and each
//! first render would take SQLite's one write lock from a read request. Rendering is
//! deterministic, so what a restart loses costs one render per plot; a finished run never
//! changes, so an entry is never stale.
use super::PlotName;
use std::collections::HashMap;
use std::sync::{Arc, Mutex};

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

#[derive(Default)]
struct Inner {
    entries: HashMap<Key, (Arc<String>, u64)>,
    bytes: usize,
    tick: u64,
}

/// The cache; cheap to share (`Arc` inside).
#[derive(Clone)]
pub struct PlotCache {
    inner: Arc<Mutex<Inner>>,
    max_bytes: usize,
}

impl Default for PlotCache {
    fn default() -> Self {
        Self::new(DEFAULT_MAX_BYTES)
    }
}

impl PlotCache {
    pub fn new(max_bytes: usize) -> Self {
        Self {
            inner: Arc::default(),
            max_bytes,
        }
    }

    /// The cached SVG, marked as just used.
    pub fn get(&self, key: &Key) -> Option<Arc<String>> {
        let mut g = self.inner.lock().unwrap_or_else(|e| e.into_inner());
        g.tick += 1;
        let tick = g.tick;
        g.entries.get_mut(key).map(|(svg, used)| {
            *used = tick;
            svg.clone()
        })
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
        let c = PlotCache::new(10);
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
}
