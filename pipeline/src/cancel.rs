//! Cooperative cancellation that also wakes every thread blocked on a channel.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, Weak};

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
    /// Tokens cancelled with this one ([`CancelToken::child`]).
    children: Mutex<Vec<Weak<Inner>>>,
}

impl CancelToken {
    pub fn new() -> Self {
        let (tx, rx) = crossbeam_channel::bounded(0);
        Self {
            inner: Arc::new(Inner {
                flag: AtomicBool::new(false),
                trigger: Mutex::new(Some(tx)),
                wake: rx,
                children: Mutex::new(Vec::new()),
            }),
        }
    }

    /// A token cancelled whenever this one is, whose own cancelling stays its own: one graph of
    /// many run in turn (a data set's item) cancels its token when it fails, and that must stop
    /// only that graph, not read as the user's Ctrl-C to the whole run.
    pub fn child(&self) -> CancelToken {
        let child = CancelToken::new();
        let mut children = self.inner.children.lock().unwrap_or_else(|e| e.into_inner());
        children.retain(|c| c.strong_count() > 0);
        children.push(Arc::downgrade(&child.inner));
        drop(children);
        if self.is_cancelled() {
            child.cancel();
        }
        child
    }

    /// Ask every stage to stop. Idempotent; safe from a signal-handler thread.
    pub fn cancel(&self) {
        Self::cancel_inner(&self.inner);
    }

    fn cancel_inner(inner: &Inner) {
        inner.flag.store(true, Ordering::SeqCst);
        let sender = inner.trigger.lock().unwrap_or_else(|e| e.into_inner()).take();
        drop(sender);
        let children = std::mem::take(&mut *inner.children.lock().unwrap_or_else(|e| e.into_inner()));
        for c in children.iter().filter_map(Weak::upgrade) {
            Self::cancel_inner(&c);
        }
    }

    pub fn is_cancelled(&self) -> bool {
        self.inner.flag.load(Ordering::Relaxed)
    }

    /// Ready (disconnected) once cancelled: for `select!`, in the runtime and in stages that wait on
    /// channels of their own (an external process's answer), so that a cancel wakes them at once.
    pub fn wake(&self) -> &Receiver<()> {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_child_stops_with_its_parent_but_not_the_parent_with_it() {
        let parent = CancelToken::new();
        let (a, b) = (parent.child(), parent.child());
        a.cancel();
        assert!(a.is_cancelled() && !parent.is_cancelled() && !b.is_cancelled());
        let grandchild = b.child();
        // A thread parked on the grandchild's wake channel is woken by the parent's cancel.
        let waiter = std::thread::spawn({
            let g = grandchild.clone();
            move || g.wake().recv().is_err()
        });
        parent.cancel();
        assert!(waiter.join().unwrap(), "the wake channel disconnected");
        assert!(b.is_cancelled() && grandchild.is_cancelled());
        assert!(
            parent.child().is_cancelled(),
            "a child of a cancelled token is born cancelled"
        );
    }

    /// Every live child hears the parent's cancel, however many were made and dropped between, and
    /// the parent's list of children does not grow with the dropped ones (a data set of thousands of
    /// items makes a child per item).
    #[test]
    fn every_live_child_is_cancelled_and_dropped_ones_are_pruned() {
        let parent = CancelToken::new();
        let kept: Vec<CancelToken> = (0..3).map(|_| parent.child()).collect();
        for _ in 0..100 {
            drop(parent.child());
        }
        let last = parent.child();
        let entries = parent.inner.children.lock().unwrap().len();
        assert_eq!(
            entries,
            kept.len() + 1,
            "entries for the {} live children",
            kept.len() + 1
        );
        parent.cancel();
        assert!(kept.iter().all(CancelToken::is_cancelled) && last.is_cancelled());
    }
}
