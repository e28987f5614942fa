//! Bounded edges: blocking send and receive that measure the time spent blocked and wake on cancel.

use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

use crossbeam_channel::{Receiver, Sender, TryRecvError, TrySendError, select};

use crate::cancel::CancelToken;

/// The receiving side is gone or the run was cancelled: the caller stops quietly. The error that
/// caused it, if any, is already recorded by the stage that failed.
#[derive(Debug)]
pub(crate) struct Stopped;

/// Send `msg`, blocking while the edge is full (backpressure). Blocked time is added to `blocked_ns`.
/// The fast path (room on the edge) takes no clock reading.
pub(crate) fn send<T>(tx: &Sender<T>, msg: T, cancel: &CancelToken, blocked_ns: &AtomicU64) -> Result<(), Stopped> {
    match tx.try_send(msg) {
        Ok(()) => Ok(()),
        Err(TrySendError::Disconnected(_)) => Err(Stopped),
        Err(TrySendError::Full(msg)) => {
            let t0 = Instant::now();
            let sent = select! {
                send(tx, msg) -> r => r.map_err(|_| Stopped),
                recv(cancel.wake()) -> _ => Err(Stopped),
            };
            blocked_ns.fetch_add(t0.elapsed().as_nanos() as u64, Ordering::Relaxed);
            sent
        }
    }
}

/// Receive the next message, blocking while the edge is empty. `None` once every producer has
/// finished and the edge is drained, or on cancel.
pub(crate) fn recv<T>(rx: &Receiver<T>, cancel: &CancelToken, blocked_ns: &AtomicU64) -> Option<T> {
    match rx.try_recv() {
        Ok(msg) => Some(msg),
        Err(TryRecvError::Disconnected) => None,
        Err(TryRecvError::Empty) => {
            let t0 = Instant::now();
            let got = select! {
                recv(rx) -> r => r.ok(),
                recv(cancel.wake()) -> _ => None,
            };
            blocked_ns.fetch_add(t0.elapsed().as_nanos() as u64, Ordering::Relaxed);
            got
        }
    }
}
