//! The demo graph: the drape graph's shape (read → pose → four pyramid levels → skin → sinks) on a
//! synthetic animated sheet, so the runtime can be run, watched and measured before the real stages
//! exist. Level k smooths the sheet at resolution 2^k × the base, as the real levels grow in cost.

use drape_pipeline::{FrameMeta, Graph, PipelineError, SinkSpec, Spec, StageError, sink_fn, source_fn, transform_fn};

/// Size and parallelism of the demo run.
#[derive(Clone, Debug)]
pub struct DemoConfig {
    pub sequences: u32,
    pub frames: u32,
    /// Grid side of the sheet at the finest level (vertices = side²).
    pub side: usize,
    /// Workers per pyramid-level stage.
    pub workers: usize,
    /// Capacity of every edge.
    pub capacity: usize,
    /// Frames per second of the synthetic motion.
    pub fps: f64,
}

impl Default for DemoConfig {
    fn default() -> Self {
        Self {
            sequences: 2,
            frames: 120,
            side: 96,
            workers: 2,
            capacity: 4,
            fps: 30.0,
        }
    }
}

/// A sheet of `side × side` vertices, metres: [side²][3].
#[derive(Clone)]
struct Sheet {
    side: usize,
    points: Vec<[f32; 3]>,
}

/// A travelling wave over a 1 m sheet at time `t` seconds.
fn wave(side: usize, t: f64) -> Sheet {
    let mut points = Vec::with_capacity(side * side);
    for j in 0..side {
        for i in 0..side {
            let (x, z) = (i as f32 / (side - 1) as f32, j as f32 / (side - 1) as f32);
            let y = 0.05 * ((6.0 * x + 4.0 * z) - 3.0 * t as f32).sin();
            points.push([x, y, z]);
        }
    }
    Sheet { side, points }
}

/// One Jacobi pass of Laplacian smoothing on every `stride`-th row and column: the stand-in for a
/// pyramid level's work, finer levels touching more vertices.
fn smooth(sheet: &mut Sheet, stride: usize) {
    let (n, src) = (sheet.side, sheet.points.clone());
    for j in (stride..n - stride).step_by(stride) {
        for i in (stride..n - stride).step_by(stride) {
            let at = |a: usize, b: usize| src[b * n + a];
            let (l, r, d, u) = (
                at(i - stride, j),
                at(i + stride, j),
                at(i, j - stride),
                at(i, j + stride),
            );
            for c in 0..3 {
                sheet.points[j * n + i][c] = 0.5 * src[j * n + i][c] + 0.125 * (l[c] + r[c] + d[c] + u[c]);
            }
        }
    }
}

/// What the demo run measured.
#[derive(Clone, Debug, Default)]
pub struct DemoSummary {
    pub frames: u64,
    /// Mean vertex height over every frame, metres (a checksum that the data went through).
    pub mean_height: f64,
    /// Mean |acceleration| of the vertices between consecutive frames, m/s².
    pub mean_acceleration: f64,
}

/// Build the demo graph. The returned closure reads the summary once the graph has run.
pub fn demo_graph(config: &DemoConfig) -> Result<(Graph, impl FnOnce() -> DemoSummary + use<>), PipelineError> {
    let DemoConfig {
        sequences,
        frames,
        side,
        workers,
        capacity,
        fps,
    } = config.clone();
    let total = sequences as u64 * frames as u64;
    let (mut seq, mut frame) = (0u32, 0u32);
    let source = source_fn(Some(total), move || {
        if seq == sequences || frames == 0 {
            return Ok(None);
        }
        let meta = FrameMeta::new(seq, frame, frame as f64 / fps).with_last(frame + 1 == frames);
        frame += 1;
        if frame == frames {
            (seq, frame) = (seq + 1, 0);
        }
        Ok(Some((meta, meta.time)))
    });

    let summary = std::sync::Arc::new(std::sync::Mutex::new(DemoSummary::default()));
    let stats = summary.clone();
    // Ordered: acceleration needs consecutive frames of one sequence.
    let mut history: Vec<Vec<[f32; 3]>> = Vec::new();
    let (mut height_sum, mut accel_sum, mut accel_count) = (0.0f64, 0.0f64, 0u64);
    let stats_sink = sink_fn(move |meta: &FrameMeta, sheet: &Sheet| {
        if meta.frame == 0 {
            history.clear();
        }
        height_sum += sheet.points.iter().map(|p| p[1] as f64).sum::<f64>() / sheet.points.len() as f64;
        if history.len() == 2 {
            let dt2 = 1.0 / (fps * fps);
            let acc: f64 = (0..sheet.points.len())
                .map(|v| {
                    let (a, b, c) = (history[0][v], history[1][v], sheet.points[v]);
                    let d: [f64; 3] = std::array::from_fn(|k| (c[k] - 2.0 * b[k] + a[k]) as f64);
                    (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt() / dt2
                })
                .sum();
            accel_sum += acc / sheet.points.len() as f64;
            accel_count += 1;
            history.remove(0);
        }
        history.push(sheet.points.clone());
        let mut s = stats.lock().map_err(|_| StageError::new("summary lock poisoned"))?;
        s.frames += 1;
        s.mean_height = height_sum / s.frames as f64;
        s.mean_acceleration = if accel_count > 0 {
            accel_sum / accel_count as f64
        } else {
            0.0
        };
        Ok(())
    });
    let count_sink = sink_fn(|_: &FrameMeta, sheet: &Sheet| {
        if sheet.points.iter().all(|p| p.iter().all(|c| c.is_finite())) {
            Ok(())
        } else {
            Err(StageError::new("non-finite vertex"))
        }
    });

    let mut graph = Graph::source("read motion", source).transform(Spec::new("pose").capacity(capacity), move |_| {
        transform_fn(move |_, t: f64| Ok(wave(side, t)))
    });
    for level in 0..4usize {
        let stride = 1usize << (3 - level);
        graph = graph.transform(
            Spec::new(format!("level {level}")).workers(workers).capacity(capacity),
            move |_| {
                transform_fn(move |_, mut sheet: Sheet| {
                    for _ in 0..4 {
                        smooth(&mut sheet, stride);
                    }
                    Ok(sheet)
                })
            },
        );
    }
    let graph = graph
        .transform(Spec::new("skin").capacity(capacity), |_| {
            transform_fn(|_, sheet: Sheet| Ok(sheet))
        })
        .sink(SinkSpec::new("stats").capacity(capacity), stats_sink)
        .sink(SinkSpec::new("validate").capacity(capacity).unordered(), count_sink)
        .build()?;
    let read = move || summary.lock().map(|s| s.clone()).unwrap_or_default();
    Ok((graph, read))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn demo_runs_every_frame_and_smoothing_matches_a_direct_computation() {
        let config = DemoConfig {
            sequences: 2,
            frames: 10,
            side: 33,
            ..DemoConfig::default()
        };
        let (graph, summary) = demo_graph(&config).unwrap();
        let report = graph.run().unwrap();
        let s = summary();
        assert_eq!((report.frames, s.frames), (20, 20));

        // The same computation without the runtime: the graph must not change the numbers.
        let mut height = 0.0;
        for _ in 0..2 {
            for f in 0..10 {
                let mut sheet = wave(33, f as f64 / 30.0);
                for level in 0..4 {
                    for _ in 0..4 {
                        smooth(&mut sheet, 1 << (3 - level));
                    }
                }
                height += sheet.points.iter().map(|p| p[1] as f64).sum::<f64>() / sheet.points.len() as f64;
            }
        }
        assert!(
            (s.mean_height - height / 20.0).abs() < 1e-12,
            "{} vs {}",
            s.mean_height,
            height / 20.0
        );
        assert!(s.mean_acceleration > 0.0);
    }

    #[test]
    fn smoothing_keeps_a_plane_flat() {
        // A plane is a fixed point of Laplacian smoothing: an analytic check of `smooth`.
        let mut sheet = Sheet {
            side: 9,
            points: (0..81).map(|i| [(i % 9) as f32, 0.25, (i / 9) as f32]).collect(),
        };
        let before = sheet.points.clone();
        smooth(&mut sheet, 1);
        assert_eq!(sheet.points, before);
    }
}
