//! Counting what arrives and cannot be used: every drop is counted by key family and reason,
//! and logged at most once per interval per counter, so a flood of garbage costs one log line.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

/// Drop counters keyed by (what, why), e.g. ("cmd", "decode").
#[derive(Debug, Clone)]
pub struct Drops {
    counts: BTreeMap<(String, String), u64>,
    logged: BTreeMap<(String, String), Instant>,
    interval: Duration,
}

impl Default for Drops {
    fn default() -> Self {
        Self::new(Duration::from_secs(5))
    }
}

impl Drops {
    /// Counters that allow one log line per counter per `interval`.
    #[must_use]
    pub fn new(interval: Duration) -> Self {
        Self { counts: BTreeMap::new(), logged: BTreeMap::new(), interval }
    }

    /// Count one drop; returns true when the caller should log it now (rate limit).
    pub fn count(&mut self, what: &str, why: &str) -> bool {
        let key = (what.to_owned(), why.to_owned());
        *self.counts.entry(key.clone()).or_insert(0) += 1;
        let now = Instant::now();
        match self.logged.get(&key) {
            Some(&t) if now.duration_since(t) < self.interval => false,
            _ => {
                self.logged.insert(key, now);
                true
            }
        }
    }

    /// Total drops.
    #[must_use]
    pub fn total(&self) -> u64 {
        self.counts.values().sum()
    }

    /// Every counter as `"what/why" → count`, in key order.
    #[must_use]
    pub fn by_reason(&self) -> BTreeMap<String, u64> {
        self.counts.iter().map(|((w, y), n)| (format!("{w}/{y}"), *n)).collect()
    }
}

/// [`Drops`] shared between threads (Zenoh callbacks count, the run loop reports).
#[derive(Debug, Clone, Default)]
pub struct SharedDrops(std::sync::Arc<std::sync::Mutex<Drops>>);

impl SharedDrops {
    /// Count one drop; true when the caller should log it now.
    pub fn count(&self, what: &str, why: &str) -> bool {
        // A poisoned lock only means another thread panicked mid-count: the counts are still usable.
        self.0.lock().unwrap_or_else(std::sync::PoisonError::into_inner).count(what, why)
    }

    /// A copy of the counters.
    #[must_use]
    pub fn snapshot(&self) -> Drops {
        self.0.lock().unwrap_or_else(std::sync::PoisonError::into_inner).clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_everything_but_logs_once_per_interval() {
        let mut d = Drops::new(Duration::from_secs(3600));
        assert!(d.count("cmd", "decode"));
        for _ in 0..99 {
            assert!(!d.count("cmd", "decode"));
        }
        assert!(d.count("frame", "version"));
        assert_eq!(d.total(), 101);
        assert_eq!(d.by_reason().get("cmd/decode"), Some(&100));
    }
}
