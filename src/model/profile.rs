//! Opt-in wall-clock totals per named phase of the CPU training step (patch fold and gather,
//! attention forward/backward, burn's dense layers, AdamW), read by the train bench. Off by
//! default: a disabled [`span`] is one relaxed atomic load.

use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

static ENABLED: AtomicBool = AtomicBool::new(false);
static TOTALS: Mutex<Vec<(&'static str, f64, u64)>> = Mutex::new(Vec::new());

/// Turns recording on or off (and clears the totals when turning it on).
pub fn enable(on: bool) {
    if on {
        TOTALS.lock().unwrap_or_else(|p| p.into_inner()).clear();
    }
    ENABLED.store(on, Ordering::Relaxed);
}

/// A timer that adds its lifetime to phase `name` when dropped (if recording is on).
pub struct Span {
    name: &'static str,
    start: Option<Instant>,
}

/// Starts timing phase `name`.
#[inline]
pub fn span(name: &'static str) -> Span {
    Span { name, start: ENABLED.load(Ordering::Relaxed).then(Instant::now) }
}

impl Drop for Span {
    fn drop(&mut self) {
        if let Some(t) = self.start {
            let secs = t.elapsed().as_secs_f64();
            let mut totals = TOTALS.lock().unwrap_or_else(|p| p.into_inner());
            match totals.iter_mut().find(|(n, _, _)| *n == self.name) {
                Some(e) => {
                    e.1 += secs;
                    e.2 += 1;
                }
                None => totals.push((self.name, secs, 1)),
            }
        }
    }
}

/// The totals so far, `(phase, seconds, calls)` in first-seen order, and clears them.
pub fn take() -> Vec<(&'static str, f64, u64)> {
    std::mem::take(&mut *TOTALS.lock().unwrap_or_else(|p| p.into_inner()))
}

#[cfg(test)]
mod tests {
    #[test]
    fn spans_add_up_only_while_enabled() {
        super::enable(true);
        for _ in 0..3 {
            let _s = super::span("test.phase");
        }
        super::enable(false);
        drop(super::span("test.off"));
        let t = super::take();
        assert!(t.iter().any(|(n, _, c)| *n == "test.phase" && *c == 3), "{t:?}");
        assert!(!t.iter().any(|(n, _, _)| *n == "test.off"));
    }
}
