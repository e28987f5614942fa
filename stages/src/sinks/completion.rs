//! Knows when every sink has finished a sequence: only then are all its outputs final, and only then
//! may a batch record it as done (a manifest written then is what resume trusts).

use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};

use drape_pipeline::StageError;

use crate::sequence::Sequence;
use crate::sinks::metrics::SequenceMetrics;

/// A sequence whose outputs are all final.
#[derive(Clone, Debug)]
pub struct CompletedSequence {
    pub id: u64,
    pub name: String,
    /// Every file written for it, in sink order.
    pub files: Vec<PathBuf>,
    pub metrics: Option<SequenceMetrics>,
}

type Hook = crate::drape::OnComplete;

#[derive(Default)]
struct Pending {
    reports: usize,
    files: Vec<PathBuf>,
    metrics: Option<SequenceMetrics>,
}

/// Shared by the sinks of one graph.
pub struct Completion {
    sinks: usize,
    pending: Mutex<HashMap<u64, Pending>>,
    done: Mutex<Vec<CompletedSequence>>,
    hook: Option<Hook>,
}

impl Completion {
    /// `sinks`: how many sinks report every sequence. `hook` runs once per completed sequence (a batch
    /// writes the item's manifest there); its error fails the run.
    pub fn new(sinks: usize, hook: Option<Hook>) -> Arc<Completion> {
        Arc::new(Completion {
            sinks,
            pending: Mutex::new(HashMap::new()),
            done: Mutex::new(Vec::new()),
            hook,
        })
    }

    /// One sink has finished `seq`, having written `files`.
    pub fn report(
        &self,
        seq: &Sequence,
        files: Vec<PathBuf>,
        metrics: Option<SequenceMetrics>,
    ) -> Result<(), StageError> {
        let complete = {
            let mut pending = self.pending.lock().expect("completion");
            let p = pending.entry(seq.id).or_default();
            p.reports += 1;
            p.files.extend(files);
            if metrics.is_some() {
                p.metrics = metrics;
            }
            if p.reports < self.sinks {
                return Ok(());
            }
            pending.remove(&seq.id).expect("present")
        };
        let c = CompletedSequence {
            id: seq.id,
            name: seq.name().into(),
            files: complete.files,
            metrics: complete.metrics,
        };
        if let Some(hook) = &self.hook {
            hook(seq, &c).map_err(|e| StageError::new(format!("{}: {e}", seq.name())))?;
        }
        self.done.lock().expect("completion").push(c);
        Ok(())
    }

    /// The sequences completed so far, in completion order.
    pub fn completed(&self) -> Vec<CompletedSequence> {
        self.done.lock().expect("completion").clone()
    }
}
