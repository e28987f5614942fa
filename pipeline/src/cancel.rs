//! Cooperative cancellation that also wakes every thread blocked on a channel.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

use crossbeam_channel::{Receiver, Sender};

/// Cancels a run. Cheap to clone; all clones share one state.
///
/// Cancelling sets a flag that stages poll between messages, and closes a channel that every blocking
/// send and receive in the runtime selects on, so no thread stays parked on a full or empty edge.
#[derive(Clone)]
pub struct CancelToken {
    inner: Arc<Inner>,
}

struct Inner {
    flag: AtomicBool,
    // Dropping the only sender disconnects `wake`, which makes it ready in every `select!`.
    trigger: Mutex<Option<Sender<()>>>,
    wake: Receiver<()>,
}

impl CancelToken {
    pub fn new() -> Self {
        let (tx, rx) = crossbeam_channel::bounded(0);
        Self {
            inner: Arc::new(Inner {
                flag: AtomicBool::new(false),
                trigger: Mutex::new(Some(tx)),
                wake: rx,
            }),
        }
    }

    /// Ask every stage to stop. Idempotent; safe from a signal-handler thread.
    pub fn cancel(&self) {
        self.inner.flag.store(true, Ordering::SeqCst);
        let sender = self.inner.trigger.lock().unwrap_or_else(|e| e.into_inner()).take();
        drop(sender);
    }

    pub fn is_cancelled(&self) -> bool {
        self.inner.flag.load(Ordering::Relaxed)
    }

    /// Ready (disconnected) once cancelled; for `select!`.
    pub(crate) fn wake(&self) -> &Receiver<()> {
        &self.inner.wake
    }
}

impl Default for CancelToken {
    fn default() -> Self {
        Self::new()
    }
}

impl std::fmt::Debug for CancelToken {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CancelToken")
            .field("cancelled", &self.is_cancelled())
            .finish()
    }
}
