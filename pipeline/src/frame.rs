//! The envelope every message travels in.

use std::fmt;

/// Where a message sits in the stream: which sequence, which frame, at what time.
///
/// Sources must emit frames in strictly increasing (sequence, frame) order; the runtime checks it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameMeta {
    /// Sequence id within the run (a batch has many).
    pub sequence: u32,
    /// Frame index within its sequence, from 0.
    pub frame: u32,
    /// Time of the frame within its sequence, seconds.
    pub time: f64,
    /// True on the last frame of its sequence, so per-sequence sinks can close their output at once.
    pub last: bool,
}

impl FrameMeta {
    pub fn new(sequence: u32, frame: u32, time: f64) -> Self {
        Self {
            sequence,
            frame,
            time,
            last: false,
        }
    }

    /// The same frame, marked (or not) as the last of its sequence.
    pub fn with_last(self, last: bool) -> Self {
        Self { last, ..self }
    }

    pub(crate) fn order_key(&self) -> (u32, u32) {
        (self.sequence, self.frame)
    }
}

impl fmt::Display for FrameMeta {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "sequence {} frame {}", self.sequence, self.frame)
    }
}

/// A message on an edge: the runtime's emission ordinal, the frame's place, and its payload.
pub(crate) struct Envelope<T> {
    pub ordinal: u64,
    pub meta: FrameMeta,
    pub payload: T,
}
