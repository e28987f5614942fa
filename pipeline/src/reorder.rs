//! Restoring emission order before a sink, with bounded memory.
//!
//! A reorder buffer alone is not bounded: while one slow worker holds frame k, the others keep
//! finishing k+1, k+2, ... and the buffer grows. So the source takes a credit before it emits ordinal
//! n: it waits until every ordered sink has delivered all ordinals below n − W. Then nothing in flight
//! is older than the slowest sink's position minus W, each reorder buffer holds fewer than W frames,
//! and nothing can deadlock, because every frame the source admitted fits in the graph.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Condvar, Mutex};
use std::time::Duration;

use crate::cancel::CancelToken;

/// The credit window shared by the source and the ordered sinks.
pub(crate) struct Window {
    limit: u64,
    /// Per ordered sink: the next ordinal it expects (= frames it has delivered).
    delivered: Vec<AtomicU64>,
    source_waiting: AtomicBool,
    lock: Mutex<()>,
    wake: Condvar,
}

impl Window {
    pub fn new(limit: u64, ordered_sinks: usize) -> Self {
        Self {
            limit: limit.max(1),
            delivered: (0..ordered_sinks).map(|_| AtomicU64::new(0)).collect(),
            source_waiting: AtomicBool::new(false),
            lock: Mutex::new(()),
            wake: Condvar::new(),
        }
    }

    fn admits(&self, ordinal: u64) -> bool {
        let released = self
            .delivered
            .iter()
            .map(|d| d.load(Ordering::SeqCst))
            .min()
            .unwrap_or(u64::MAX);
        ordinal < released.saturating_add(self.limit)
    }

    /// Block until `ordinal` may enter the graph. False if cancelled while waiting.
    pub fn admit(&self, ordinal: u64, cancel: &CancelToken) -> bool {
        if self.admits(ordinal) {
            return true;
        }
        let mut guard = self.lock.lock().unwrap_or_else(|e| e.into_inner());
        loop {
            // Announce the wait before re-checking, so a sink that advances after the check sees
            // the flag and notifies (both sides use SeqCst).
            self.source_waiting.store(true, Ordering::SeqCst);
            if self.admits(ordinal) {
                self.source_waiting.store(false, Ordering::SeqCst);
                return true;
            }
            if cancel.is_cancelled() {
                return false;
            }
            // The timeout only bounds how late a cancel is noticed; advances notify.
            guard = self
                .wake
                .wait_timeout(guard, Duration::from_millis(20))
                .unwrap_or_else(|e| e.into_inner())
                .0;
        }
    }

    /// Ordered sink `sink` has delivered every ordinal below `next`.
    pub fn advance(&self, sink: usize, next: u64) {
        self.delivered[sink].store(next, Ordering::SeqCst);
        if self.source_waiting.load(Ordering::SeqCst) {
            let _guard = self.lock.lock().unwrap_or_else(|e| e.into_inner());
            self.wake.notify_all();
        }
    }
}

/// Holds out-of-order arrivals until the gap before them is filled. O(1) per frame.
pub(crate) struct Reorder<T> {
    next: u64,
    pending: VecDeque<Option<T>>,
}

impl<T> Reorder<T> {
    pub fn new() -> Self {
        Self {
            next: 0,
            pending: VecDeque::new(),
        }
    }

    /// The next ordinal to deliver.
    pub fn next(&self) -> u64 {
        self.next
    }

    /// Frames held back, waiting for an earlier one.
    pub fn held(&self) -> usize {
        self.pending.iter().filter(|p| p.is_some()).count()
    }

    pub fn push(&mut self, ordinal: u64, item: T) {
        debug_assert!(ordinal >= self.next, "ordinal {ordinal} delivered twice");
        let slot = (ordinal - self.next) as usize;
        if self.pending.len() <= slot {
            self.pending.resize_with(slot + 1, || None);
        }
        self.pending[slot] = Some(item);
    }

    /// The next frame in order, if it has arrived.
    pub fn pop(&mut self) -> Option<T> {
        match self.pending.front() {
            Some(Some(_)) => {
                self.next += 1;
                self.pending.pop_front().flatten()
            }
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reorder_restores_order_from_any_permutation() {
        let arrivals = [3u64, 0, 4, 1, 2, 6, 5];
        let mut r = Reorder::new();
        let mut out = Vec::new();
        for &o in &arrivals {
            r.push(o, o);
            while let Some(x) = r.pop() {
                out.push(x);
            }
        }
        assert_eq!(out, (0..7).collect::<Vec<_>>());
        assert_eq!(r.held(), 0);
        assert_eq!(r.next(), 7);
    }

    #[test]
    fn window_blocks_beyond_limit_until_sinks_advance() {
        let w = std::sync::Arc::new(Window::new(4, 2));
        let cancel = CancelToken::new();
        assert!(w.admits(3));
        assert!(!w.admits(4));
        w.advance(0, 10);
        // The slowest sink decides.
        assert!(!w.admits(4));
        let w2 = w.clone();
        let t = std::thread::spawn(move || w2.admit(5, &CancelToken::new()));
        std::thread::sleep(Duration::from_millis(30));
        assert!(!t.is_finished());
        w.advance(1, 2);
        assert!(t.join().unwrap());
        // A cancelled wait gives up.
        cancel.cancel();
        assert!(!w.admit(100, &cancel));
    }
}
