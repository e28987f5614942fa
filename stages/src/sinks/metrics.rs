//! The run's numbers per sequence: collisions with the body, and temporal coherence — the frame-to-frame
//! jitter, the mean garment vertex acceleration minus the body's (m/s²). With the latents fixed per
//! sequence a network drape moves like the body; fresh noise per frame would add tens of m/s².

use std::sync::Arc;

use drape_pipeline::{FrameMeta, Sink, StageError};

use crate::frame::DrapedFrame;
use crate::sinks::completion::Completion;

#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SequenceMetrics {
    pub frames: usize,
    pub garment_vertices: usize,
    /// Mean over frames of the share of garment vertices inside the body before the push-out, %.
    pub inside_percent: f64,
    /// Garment vertices the push-out moved, summed over frames.
    pub pushed: u64,
    /// Mean |second difference| · fps² over garment vertices and frames, m/s².
    pub garment_acceleration: f64,
    /// The same over the body's vertices, m/s².
    pub body_acceleration: f64,
}

impl SequenceMetrics {
    /// Frame-to-frame jitter: garment acceleration minus the body's, m/s².
    pub fn jitter(&self) -> f64 {
        self.garment_acceleration - self.body_acceleration
    }
}

/// Mean |a − 2b + c| over points, in units of the inputs per frame².
fn mean_second_difference(a: &[[f32; 3]], b: &[[f32; 3]], c: &[[f32; 3]]) -> f64 {
    let n = a.len().max(1) as f64;
    a.iter()
        .zip(b)
        .zip(c)
        .map(|((a, b), c)| {
            let d: [f64; 3] = std::array::from_fn(|k| a[k] as f64 - 2.0 * b[k] as f64 + c[k] as f64);
            (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
        })
        .sum::<f64>()
        / n
}

/// A frame's garment and body points.
type Points = (Vec<[f32; 3]>, Vec<[f32; 3]>);

struct Running {
    id: u64,
    m: SequenceMetrics,
    inside_sum: f64,
    /// The last two frames' (garment, body), oldest first.
    history: Vec<Points>,
    acc_sum: (f64, f64),
    acc_frames: usize,
}

pub struct MetricsSink {
    pub completion: Arc<Completion>,
    running: Option<Running>,
}

impl MetricsSink {
    pub fn new(completion: Arc<Completion>) -> MetricsSink {
        MetricsSink {
            completion,
            running: None,
        }
    }
}

impl Sink for MetricsSink {
    type In = DrapedFrame;

    fn write(&mut self, meta: &FrameMeta, f: &DrapedFrame) -> Result<(), StageError> {
        if self.running.as_ref().is_none_or(|r| r.id != f.seq.id) {
            self.running = Some(Running {
                id: f.seq.id,
                m: SequenceMetrics {
                    garment_vertices: f.garment.len(),
                    ..Default::default()
                },
                inside_sum: 0.0,
                history: Vec::with_capacity(3),
                acc_sum: (0.0, 0.0),
                acc_frames: 0,
            });
        }
        let r = self.running.as_mut().expect("set above");
        r.m.frames += 1;
        r.inside_sum += 100.0 * f.inside as f64 / f.garment.len().max(1) as f64;
        r.m.pushed += f.pushed as u64;
        if r.history.len() == 2 {
            let fps2 = f.seq.fps * f.seq.fps;
            let (g0, b0) = &r.history[0];
            let (g1, b1) = &r.history[1];
            r.acc_sum.0 += mean_second_difference(g0, g1, &f.garment) * fps2;
            r.acc_sum.1 += mean_second_difference(b0, b1, &f.body) * fps2;
            r.acc_frames += 1;
            r.history.remove(0);
        }
        r.history.push((f.garment.clone(), f.body.clone()));
        if meta.last {
            let mut r = self.running.take().expect("running");
            r.m.inside_percent = r.inside_sum / r.m.frames as f64;
            let n = r.acc_frames.max(1) as f64;
            r.m.garment_acceleration = r.acc_sum.0 / n;
            r.m.body_acceleration = r.acc_sum.1 / n;
            self.completion.report(&f.seq, Vec::new(), Some(r.m))?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn second_difference_of_a_parabola_is_its_acceleration() {
        // x(t) = ½·a·t² sampled at t = 0, 1, 2 frames: a − 2b + c = a (per frame²).
        let a = 3.0f32;
        let x = |t: f32| [0.5 * a * t * t, 0.0, 0.0];
        let d = mean_second_difference(&[x(0.0)], &[x(1.0)], &[x(2.0)]);
        assert!((d - a as f64).abs() < 1e-6, "{d}");
        // Uniform motion has none.
        assert_eq!(
            mean_second_difference(&[[0.0; 3]], &[[1.0, 0.0, 0.0]], &[[2.0, 0.0, 0.0]]),
            0.0
        );
    }
}
