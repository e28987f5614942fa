//! The source of the drape graph: prepares each sequence in turn ([`Sequence::prepare`]) and emits its
//! frames with the body pose retargeted from the motion. A sequence that fails to prepare is recorded in
//! the [`RunLog`] and skipped, so one bad item of a batch does not stop the others.

use std::collections::VecDeque;
use std::sync::{Arc, Mutex};

use drape_formats::motion::{Motion, read_motion};
use drape_pipeline::{FrameMeta, Source, StageError};

use crate::frame::DrapeFrame;
use crate::sequence::{RunOptions, Sequence, SequenceError, SequenceSpec};

/// What happened to each sequence, for the run summary.
#[derive(Default)]
pub struct RunLog {
    /// Sequences that started streaming, in order: name, frames, registration error (mean, max) in m.
    pub started: Vec<StartedSequence>,
    pub failed: Vec<SequenceError>,
}

pub struct StartedSequence {
    pub id: u64,
    pub name: String,
    pub frames: usize,
    pub fps: f64,
    pub registration: Option<(f32, f32)>,
    /// What draped it: the model (with its card's figures) or the baseline.
    pub draped_with: String,
}

pub type SharedLog = Arc<Mutex<RunLog>>;

pub struct MotionSource {
    /// Sequences to come, with the motion already read for the first (counting its frames read it).
    pending: VecDeque<(SequenceSpec, Option<Motion>)>,
    opts: RunOptions,
    log: SharedLog,
    next_id: u64,
    current: Option<(Arc<Sequence>, usize)>,
    total: Option<u64>,
}

impl MotionSource {
    /// `total` frames for the progress bar come from a cheap first read of each motion (a motion that
    /// fails to read counts 0 and fails again, with its message, when its turn comes).
    pub fn new(specs: Vec<SequenceSpec>, opts: RunOptions, log: SharedLog) -> MotionSource {
        let mut total = 0;
        let mut pending = VecDeque::with_capacity(specs.len());
        for (i, s) in specs.into_iter().enumerate() {
            let m = read_motion(&s.motion).ok();
            total += m
                .as_ref()
                .and_then(|m| s.frames.resolve(m.frames()).ok())
                .map_or(0, |r| r.len() as u64);
            // Keep the first motion (it is prepared at once); later ones are read again in turn, so
            // that a batch holds one motion at a time.
            pending.push_back((s, if i == 0 { m } else { None }));
        }
        MotionSource {
            pending,
            opts,
            log,
            next_id: 0,
            current: None,
            total: Some(total),
        }
    }

    /// The next sequence that prepares, recording the ones that fail.
    fn next_sequence(&mut self) -> Option<Arc<Sequence>> {
        while let Some((spec, motion)) = self.pending.pop_front() {
            let id = self.next_id;
            self.next_id += 1;
            match Sequence::prepare(id, spec, motion, &self.opts) {
                Ok(s) => {
                    let mut log = self.log.lock().expect("run log");
                    log.started.push(StartedSequence {
                        id,
                        name: s.name().into(),
                        frames: s.frames.len(),
                        fps: s.fps,
                        registration: s.registration,
                        draped_with: match (&s.model, &self.opts.model) {
                            (Some(_), Some(set)) => set.describe(s.topology_kind()),
                            (_, set) => match set.as_ref().and_then(|set| set.shipped_skips(&s.garment)) {
                                Some(why) => format!("baseline (the template skinned with the body: {why})"),
                                None => "baseline (the template skinned with the body, no network)".into(),
                            },
                        },
                    });
                    return Some(Arc::new(s));
                }
                Err(e) => self.log.lock().expect("run log").failed.push(e),
            }
        }
        None
    }
}

impl Source for MotionSource {
    type Out = DrapeFrame;

    fn next(&mut self) -> Result<Option<(FrameMeta, DrapeFrame)>, StageError> {
        if self.current.as_ref().is_none_or(|(s, i)| *i >= s.frames.len()) {
            self.current = self.next_sequence().map(|s| (s, 0));
        }
        let Some((seq, i)) = self.current.as_mut() else {
            return Ok(None);
        };
        let f = seq.frames.start + *i;
        let n = seq.frames.len();
        let meta = FrameMeta::new(seq.id as u32, *i as u32, *i as f64 / seq.fps).with_last(*i + 1 == n);
        let pose = seq.retargeter.pose(&seq.motion, f);
        if let Some(bad) = pose.rotations.iter().position(|q| !q.is_finite()) {
            return Err(StageError::new(format!(
                "{}: {}: frame {f}: joint {bad} rotation is not finite",
                seq.name(),
                seq.spec.motion.display()
            )));
        }
        *i += 1;
        let frame = DrapeFrame {
            seq: seq.clone(),
            motion_frame: f,
            pose,
            garment_frame: None,
            body: Vec::new(),
            model: None,
        };
        Ok(Some((meta, frame)))
    }

    fn total_frames(&self) -> Option<u64> {
        self.total
    }
}
