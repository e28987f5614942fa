//! Per-stage counters, live snapshots for progress, and the run report that names the bottleneck.

use std::fmt;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

/// What role a stage plays in the graph.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StageKind {
    Source,
    Transform,
    Sink,
}

/// Counters one stage's workers share. Relaxed atomics: they are statistics, not synchronisation.
#[derive(Default)]
pub(crate) struct StageCounters {
    pub frames_in: AtomicU64,
    pub frames_out: AtomicU64,
    pub busy_ns: AtomicU64,
    pub blocked_in_ns: AtomicU64,
    pub blocked_out_ns: AtomicU64,
}

impl StageCounters {
    pub fn add(counter: &AtomicU64, value: u64) {
        counter.fetch_add(value, Ordering::Relaxed);
    }
}

/// A stage's static description plus its live counters.
pub(crate) struct StageInfo {
    pub name: String,
    pub kind: StageKind,
    pub workers: usize,
    pub counters: std::sync::Arc<StageCounters>,
}

impl StageInfo {
    pub fn report(&self, wall: Duration) -> StageReport {
        let c = &self.counters;
        let ns = |a: &AtomicU64| Duration::from_nanos(a.load(Ordering::Relaxed));
        let busy = ns(&c.busy_ns);
        let capacity = wall.as_secs_f64() * self.workers as f64;
        StageReport {
            name: self.name.clone(),
            kind: self.kind,
            workers: self.workers,
            frames_in: c.frames_in.load(Ordering::Relaxed),
            frames_out: c.frames_out.load(Ordering::Relaxed),
            busy,
            blocked_in: ns(&c.blocked_in_ns),
            blocked_out: ns(&c.blocked_out_ns),
            utilisation: if capacity > 0.0 {
                busy.as_secs_f64() / capacity
            } else {
                0.0
            },
        }
    }
}

/// One stage's figures. Times are summed over the stage's workers.
#[derive(Clone, Debug)]
pub struct StageReport {
    pub name: String,
    pub kind: StageKind,
    pub workers: usize,
    /// Frames received (a source counts the frames it produced here too).
    pub frames_in: u64,
    /// Frames passed on (a sink counts the frames it wrote).
    pub frames_out: u64,
    /// Time inside the stage's own code.
    pub busy: Duration,
    /// Time waiting for input (upstream too slow).
    pub blocked_in: Duration,
    /// Time waiting for room downstream (downstream too slow: backpressure).
    pub blocked_out: Duration,
    /// busy / (workers × wall time), 0..1: how much of its capacity the stage used.
    pub utilisation: f64,
}

/// Live figures during a run, for progress display.
#[derive(Clone, Debug)]
pub struct Snapshot {
    pub elapsed: Duration,
    /// Frames the source will produce, if it knows.
    pub total_frames: Option<u64>,
    /// Frames every sink has written (the slowest sink's count).
    pub frames_done: u64,
    pub stages: Vec<StageReport>,
}

/// The run summary.
#[derive(Clone, Debug)]
pub struct RunReport {
    pub wall: Duration,
    /// Frames every sink has written.
    pub frames: u64,
    pub stages: Vec<StageReport>,
}

impl RunReport {
    /// The stage that limits throughput: the highest utilisation (busy share of its workers' time).
    /// A stage that is busy while the others wait on it is what to scale or optimise first.
    pub fn bottleneck(&self) -> Option<&StageReport> {
        self.stages
            .iter()
            .max_by(|a, b| a.utilisation.total_cmp(&b.utilisation))
    }

    pub fn frames_per_second(&self) -> f64 {
        let s = self.wall.as_secs_f64();
        if s > 0.0 { self.frames as f64 / s } else { 0.0 }
    }
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

impl fmt::Display for RunReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let width = self.stages.iter().map(|s| s.name.len()).max().unwrap_or(5).max(5);
        writeln!(
            f,
            "{:<width$}  {:>7}  {:>8}  {:>8}  {:>10}  {:>12}  {:>13}  {:>6}",
            "stage", "workers", "in", "out", "busy ms", "wait in ms", "wait out ms", "util"
        )?;
        for s in &self.stages {
            writeln!(
                f,
                "{:<width$}  {:>7}  {:>8}  {:>8}  {:>10.1}  {:>12.1}  {:>13.1}  {:>5.0}%",
                s.name,
                s.workers,
                s.frames_in,
                s.frames_out,
                ms(s.busy),
                ms(s.blocked_in),
                ms(s.blocked_out),
                s.utilisation * 100.0
            )?;
        }
        write!(
            f,
            "{} frames in {:.3} s ({:.1} frames/s)",
            self.frames,
            self.wall.as_secs_f64(),
            self.frames_per_second()
        )?;
        if let Some(b) = self.bottleneck() {
            write!(f, "; bottleneck: '{}' ({:.0}% busy)", b.name, b.utilisation * 100.0)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Frames per second: frames over the wall time (60 frames in 1.5 s is 40 frames/s), and 0, not
    /// infinity or NaN, for a run that took no measurable time.
    #[test]
    fn frames_per_second_is_frames_over_the_wall_time() {
        let report = |wall, frames| RunReport {
            wall,
            frames,
            stages: Vec::new(),
        };
        assert_eq!(report(Duration::from_millis(1500), 60).frames_per_second(), 40.0);
        assert_eq!(report(Duration::from_millis(250), 3).frames_per_second(), 12.0);
        assert_eq!(report(Duration::ZERO, 5).frames_per_second(), 0.0);
    }
}
