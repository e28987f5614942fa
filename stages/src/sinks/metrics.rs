//! The run's numbers per sequence: collisions with the body, edge strain against the template, and
//! temporal coherence — the frame-to-frame jitter, the mean garment vertex acceleration minus the body's
//! (m/s²). With the latents fixed per sequence a network drape moves like the body; fresh noise per frame
//! would add tens of m/s². The same figures per frame feed the quality report (`crate::report`).

use drape_body::garment::mesh::unique_edges;
use drape_pipeline::FrameMeta;
use drape_sim::cloth::Link;
use drape_sim::edge_strain;

use crate::frame::DrapedFrame;
use crate::sequence::Sequence;
use crate::sinks::per_sequence::{Finished, SequenceSink, SinkError};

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
    /// Mean over frames of the share inside the body after the push-out, % (`None`: not measured).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub inside_after_percent: Option<f64>,
    /// Mean over frames of the mean edge strain |l − l₀| / l₀ against the (shaped) template, %.
    #[serde(default)]
    pub mean_strain_percent: f64,
    /// The largest edge strain of any edge in any frame, %.
    #[serde(default)]
    pub max_strain_percent: f64,
    /// The figures of every frame, in order (kept out of manifests: the report file carries them).
    #[serde(skip)]
    pub per_frame: Vec<FrameQuality>,
}

/// One frame's quality figures.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FrameQuality {
    /// The motion's frame number.
    pub frame: usize,
    /// Garment vertices inside the body before the push-out, %.
    pub inside_percent: f64,
    /// The same after the push-out, % (`None`: not measured).
    pub inside_after_percent: Option<f64>,
    /// Mean and largest edge strain against the template, %.
    pub mean_strain_percent: f64,
    pub max_strain_percent: f64,
    /// Mean |p(t+1) − 2p(t) + p(t−1)| · fps² of the garment's and the body's vertices, m/s² (`None` on
    /// the first and last frame, which have no central difference).
    pub garment_acceleration: Option<f64>,
    pub body_acceleration: Option<f64>,
}

impl SequenceMetrics {
    /// Frame-to-frame jitter: garment acceleration minus the body's, m/s².
    pub fn jitter(&self) -> f64 {
        self.garment_acceleration - self.body_acceleration
    }

    /// A sequence's figures from its frames' (in frame order) and the vertices the push-out moved:
    /// means over frames (accelerations over the frames that have one), the largest strain. The one
    /// definition for a whole run and for the chunks of a farm job stitched together (`crate::farm`),
    /// so both give the same bits: every sum runs over the frames in order.
    pub fn from_frames(per_frame: Vec<FrameQuality>, garment_vertices: usize, pushed: u64) -> SequenceMetrics {
        let frames = per_frame.len();
        let n = frames.max(1) as f64;
        let mean = |v: &mut dyn Iterator<Item = f64>| v.sum::<f64>() / n;
        let after: Vec<f64> = per_frame.iter().filter_map(|f| f.inside_after_percent).collect();
        let acc: Vec<(f64, f64)> = per_frame
            .iter()
            .filter_map(|f| Some((f.garment_acceleration?, f.body_acceleration?)))
            .collect();
        let acc_n = acc.len().max(1) as f64;
        SequenceMetrics {
            frames,
            garment_vertices,
            inside_percent: mean(&mut per_frame.iter().map(|f| f.inside_percent)),
            pushed,
            garment_acceleration: acc.iter().map(|a| a.0).sum::<f64>() / acc_n,
            body_acceleration: acc.iter().map(|a| a.1).sum::<f64>() / acc_n,
            inside_after_percent: (!after.is_empty()).then(|| after.iter().sum::<f64>() / n),
            mean_strain_percent: mean(&mut per_frame.iter().map(|f| f.mean_strain_percent)),
            max_strain_percent: per_frame.iter().map(|f| f.max_strain_percent).fold(0.0, f64::max),
            per_frame,
        }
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

pub struct Running {
    garment_vertices: usize,
    pushed: u64,
    per_frame: Vec<FrameQuality>,
    /// The last two frames' (garment, body), oldest first.
    history: Vec<Points>,
    /// The garment's edges with their rest lengths on the shaped template, m.
    edges: Vec<Link>,
}

/// Measures each sequence (run through [`PerSequence`](crate::sinks::PerSequence)).
pub struct MetricsSink {
    /// A farm chunk: only these motion frames count; the frames around them are the accelerations'
    /// neighbours (`crate::drape::ChunkWindow`).
    pub window: Option<std::ops::Range<usize>>,
}

impl MetricsSink {
    pub fn new(window: Option<std::ops::Range<usize>>) -> MetricsSink {
        MetricsSink { window }
    }
}

impl SequenceSink for MetricsSink {
    type Open = Running;

    fn open(&mut self, seq: &Sequence) -> Result<Running, SinkError> {
        {
            let shaped = seq.garment.shaped(&seq.topology.topology, &seq.betas); // [N] m
            let edges = unique_edges(&seq.garment.faces)
                .into_iter()
                .map(|(a, b)| Link {
                    a,
                    b,
                    rest: shaped[a as usize].distance(shaped[b as usize]),
                })
                .collect();
            Ok(Running {
                garment_vertices: seq.garment.num_vertices(),
                pushed: 0,
                per_frame: Vec::new(),
                history: Vec::with_capacity(3),
                edges,
            })
        }
    }

    fn write(&mut self, r: &mut Running, _meta: &FrameMeta, f: &DrapedFrame) -> Result<(), SinkError> {
        let nv = f.garment.len().max(1) as f64;
        let counted = self.window.as_ref().is_none_or(|w| w.contains(&f.motion_frame));
        if counted {
            r.pushed += f.pushed as u64;
        }
        let inside = 100.0 * f.inside as f64 / nv;
        let inside_after = f.inside_after.map(|n| 100.0 * n as f64 / nv);
        let points: Vec<glam::Vec3> = f.garment.iter().map(|&p| p.into()).collect();
        let (mean_strain, max_strain) = edge_strain(&points, &r.edges);
        if r.history.len() == 2 {
            let fps2 = f.seq.fps * f.seq.fps;
            let (g0, b0) = &r.history[0];
            let (g1, b1) = &r.history[1];
            let (ga, ba) = (
                mean_second_difference(g0, g1, &f.garment) * fps2,
                mean_second_difference(b0, b1, &f.body) * fps2,
            );
            r.history.remove(0);
            // The difference is centred on the previous frame.
            if let Some(prev) = r.per_frame.last_mut() {
                prev.garment_acceleration = Some(ga);
                prev.body_acceleration = Some(ba);
            }
        }
        r.history.push((f.garment.clone(), f.body.clone()));
        r.per_frame.push(FrameQuality {
            frame: f.motion_frame,
            inside_percent: inside,
            inside_after_percent: inside_after,
            mean_strain_percent: 100.0 * mean_strain as f64,
            max_strain_percent: 100.0 * max_strain as f64,
            garment_acceleration: None,
            body_acceleration: None,
        });
        Ok(())
    }

    fn finish(&mut self, r: Running, _seq: &Sequence) -> Result<Finished, SinkError> {
        let mut per_frame = r.per_frame;
        if let Some(w) = &self.window {
            per_frame.retain(|q| w.contains(&q.frame));
        }
        Ok(Finished {
            files: Vec::new(),
            metrics: Some(SequenceMetrics::from_frames(per_frame, r.garment_vertices, r.pushed)),
        })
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
