//! The run summary users read after `drape run` and `drape batch`: per sequence, frames, collisions and
//! the frame-to-frame jitter, and the files written.

use std::fmt::Write as _;

use crate::sinks::completion::CompletedSequence;

/// A table of completed sequences, one row each, and the files they wrote.
pub fn table(done: &[CompletedSequence]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:<32} {:>7} {:>9} {:>10} {:>12} {:>12} {:>10}",
        "sequence", "frames", "inside %", "pushed", "garment m/s²", "body m/s²", "jitter"
    );
    for c in done {
        let m = c.metrics.clone().unwrap_or_default();
        let _ = writeln!(
            s,
            "{:<32} {:>7} {:>9.2} {:>10} {:>12.3} {:>12.3} {:>10.3}",
            c.name,
            m.frames,
            m.inside_percent,
            m.pushed,
            m.garment_acceleration,
            m.body_acceleration,
            m.jitter()
        );
    }
    let _ = writeln!(
        s,
        "inside %: garment vertices inside the body before the push-out; jitter: mean garment vertex acceleration minus the body's (m/s²)"
    );
    for c in done {
        for f in &c.files {
            let _ = writeln!(s, "wrote {}", f.display());
        }
    }
    s
}
