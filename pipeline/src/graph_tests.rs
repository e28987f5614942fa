//! Behaviour of whole graphs: delivery, order, backpressure, errors, panics, cancellation, metrics.

use std::collections::HashSet;
use std::sync::atomic::{AtomicBool, AtomicI64, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use proptest::prelude::*;

use crate::*;

/// A source of `n` frames over `sequences` sequences; payload = global index.
fn counting_source(n: u64, sequences: u32) -> impl Source<Out = u64> {
    let per = n.div_ceil(sequences.max(1) as u64).max(1);
    let mut i = 0u64;
    source_fn(Some(n), move || {
        if i == n {
            return Ok(None);
        }
        let (seq, frame) = ((i / per) as u32, (i % per) as u32);
        let last = frame as u64 == per - 1 || i == n - 1;
        let meta = FrameMeta::new(seq, frame, frame as f64 / 30.0).with_last(last);
        i += 1;
        Ok(Some((meta, i - 1)))
    })
}

/// A source that never ends: only cancellation or an error can stop a graph fed by it.
fn endless_source() -> impl Source<Out = u64> {
    let mut i = 0u64;
    source_fn(None, move || {
        i += 1;
        Ok(Some((FrameMeta::new(0, (i - 1) as u32, 0.0), i - 1)))
    })
}

/// Records what a sink saw and whether it was finished or aborted.
#[derive(Default)]
struct Record {
    seen: Mutex<Vec<(FrameMeta, u64)>>,
    finished: AtomicBool,
    aborted: AtomicBool,
}

struct RecordingSink {
    record: Arc<Record>,
    delay: Duration,
    fail_at: Option<u64>,
}

impl Sink for RecordingSink {
    type In = u64;
    fn write(&mut self, meta: &FrameMeta, payload: &u64) -> Result<(), StageError> {
        if !self.delay.is_zero() {
            std::thread::sleep(self.delay);
        }
        if self.fail_at == Some(*payload) {
            return Err(StageError::new(format!("disk full writing payload {payload}")));
        }
        self.record.seen.lock().unwrap().push((*meta, *payload));
        Ok(())
    }
    fn finish(&mut self) -> Result<(), StageError> {
        self.record.finished.store(true, Ordering::SeqCst);
        Ok(())
    }
    fn abort(&mut self) {
        self.record.aborted.store(true, Ordering::SeqCst);
    }
}

fn recorder(delay: Duration) -> (Arc<Record>, RecordingSink) {
    let r = Arc::new(Record::default());
    (
        r.clone(),
        RecordingSink {
            record: r,
            delay,
            fail_at: None,
        },
    )
}

/// A deterministic pseudo-random delay per payload, so multi-worker stages finish out of order.
fn jitter(x: u64, salt: u64, max_us: u64) -> Duration {
    let h = (x ^ salt).wrapping_mul(0x9E37_79B9_7F4A_7C15).rotate_left(17);
    Duration::from_micros(if max_us == 0 { 0 } else { h % (max_us + 1) })
}

#[test]
fn multi_worker_stages_finish_out_of_order_and_ordered_sinks_see_order() {
    let completions = Arc::new(Mutex::new(Vec::new()));
    let c2 = completions.clone();
    let (ordered, ordered_sink) = recorder(Duration::ZERO);
    let (unordered, unordered_sink) = recorder(Duration::ZERO);
    let graph = Graph::source("read", counting_source(300, 3))
        .transform(Spec::new("slow-ish").workers(4).capacity(8), move |_| {
            let c = c2.clone();
            transform_fn(move |_, x: u64| {
                std::thread::sleep(jitter(x, 1, 300));
                c.lock().unwrap().push(x);
                Ok(x * 10)
            })
        })
        .transform(Spec::new("plus-one").workers(3), |_| {
            transform_fn(|_, x: u64| Ok(x + 1))
        })
        .sink(SinkSpec::new("ordered"), ordered_sink)
        .sink(SinkSpec::new("unordered").unordered(), unordered_sink)
        .build()
        .unwrap();
    let report = graph.run().unwrap();

    // The workers really did finish out of order, so the order below is the reorder step's work.
    let done = completions.lock().unwrap().clone();
    assert!(
        done.windows(2).any(|w| w[0] > w[1]),
        "workers finished in order; the test proves nothing"
    );

    let seen = ordered.seen.lock().unwrap();
    let payloads: Vec<u64> = seen.iter().map(|(_, p)| *p).collect();
    assert_eq!(payloads, (0..300).map(|x| x * 10 + 1).collect::<Vec<_>>());
    let keys: Vec<(u32, u32)> = seen.iter().map(|(m, _)| (m.sequence, m.frame)).collect();
    assert!(keys.windows(2).all(|w| w[0] < w[1]), "(sequence, frame) order broken");
    assert_eq!(
        seen.iter().filter(|(m, _)| m.last).count(),
        3,
        "one last frame per sequence"
    );

    let mut other: Vec<u64> = unordered.seen.lock().unwrap().iter().map(|(_, p)| *p).collect();
    other.sort();
    assert_eq!(
        other, payloads,
        "the unordered sink must still see every frame exactly once"
    );
    assert!(ordered.finished.load(Ordering::SeqCst) && !ordered.aborted.load(Ordering::SeqCst));
    assert_eq!(report.frames, 300);
}

/// A payload that counts how many of its kind are alive.
struct Counted {
    live: Arc<AtomicI64>,
}

impl Counted {
    fn new(live: &Arc<AtomicI64>, peak: &AtomicI64) -> Self {
        let now = live.fetch_add(1, Ordering::SeqCst) + 1;
        peak.fetch_max(now, Ordering::SeqCst);
        Self { live: live.clone() }
    }
}

impl Drop for Counted {
    fn drop(&mut self) {
        self.live.fetch_sub(1, Ordering::SeqCst);
    }
}

#[test]
fn backpressure_bounds_live_messages_under_a_slow_sink() {
    let live = Arc::new(AtomicI64::new(0));
    let peak = Arc::new(AtomicI64::new(0));
    let (l2, p2) = (live.clone(), peak.clone());
    let n = 400u32;
    let mut i = 0u32;
    let source = source_fn(Some(n as u64), move || {
        if i == n {
            return Ok(None);
        }
        i += 1;
        Ok(Some((FrameMeta::new(0, i - 1, 0.0), Counted::new(&l2, &p2))))
    });
    let slow = sink_fn(|_, _: &Counted| {
        std::thread::sleep(Duration::from_micros(500));
        Ok(())
    });
    let fast = sink_fn(|_, _: &Counted| Ok(()));
    let graph = Graph::source("make", source)
        // A transform that replaces each payload (drops the input, makes a new output).
        .transform(Spec::new("a").workers(3).capacity(2), |_| {
            transform_fn(|_, c: Counted| Ok(c))
        })
        .transform(Spec::new("b").workers(2).capacity(3), |_| {
            transform_fn(|_, c: Counted| Ok(c))
        })
        .sink(SinkSpec::new("slow").capacity(2), slow)
        .sink(SinkSpec::new("fast").capacity(5).unordered(), fast)
        .build()
        .unwrap();
    let bound = graph.max_in_flight();
    let report = graph.run().unwrap();
    let peak = peak.load(Ordering::SeqCst);
    assert_eq!(live.load(Ordering::SeqCst), 0, "every payload dropped at the end");
    assert!(
        peak as u64 <= bound,
        "peak {peak} live messages exceeds the bound {bound}"
    );
    assert!(bound < n as u64 / 4, "bound {bound} is no bound for {n} frames");
    // The slow sink throttled the whole graph: upstream stages spent time blocked on output.
    let a = report.stages.iter().find(|s| s.name == "a").unwrap();
    assert!(
        a.blocked_out > Duration::from_millis(20),
        "stage a was not blocked by the slow sink: {report}"
    );
    assert_eq!(report.bottleneck().unwrap().name, "slow", "{report}");
}

/// The bound is the sum of what each part can hold, as `max_in_flight` documents it: the source's
/// one frame; per transform, its input edge's capacity and one frame per worker; per sink, its edge's
/// capacity and the one it is writing; and with an ordered sink, the frames an unordered sink may
/// still hold beyond the credit window. Not only an upper bound (the test above): this one.
#[test]
fn the_in_flight_bound_counts_every_edge_worker_and_sink() {
    let graph = |ordered_too: bool| {
        let source = source_fn(Some(0), || Ok(None::<(FrameMeta, u32)>));
        let g = Graph::source("make", source)
            .transform(Spec::new("a").workers(3).capacity(2), |_| {
                transform_fn(|_, x: u32| Ok(x))
            })
            .transform(Spec::new("b").workers(2).capacity(7), |_| {
                transform_fn(|_, x: u32| Ok(x))
            });
        let g = if ordered_too {
            g.sink(SinkSpec::new("ordered").capacity(4), sink_fn(|_, _: &u32| Ok(())))
                .sink(
                    SinkSpec::new("loose").capacity(5).unordered(),
                    sink_fn(|_, _: &u32| Ok(())),
                )
        } else {
            g.sink(
                SinkSpec::new("loose").capacity(5).unordered(),
                sink_fn(|_, _: &u32| Ok(())),
            )
        };
        g.build().unwrap().max_in_flight()
    };
    let (source, a, b) = (1, 2 + 3, 7 + 2);
    // Unordered sinks only: every slot holds at most one frame.
    assert_eq!(graph(false), source + a + b + (5 + 1));
    // An ordered sink: the window (all slots) plus what the unordered sink may hold past it.
    let slots = source + a + b + (4 + 1) + (5 + 1);
    assert_eq!(graph(true), slots + (5 + 1));
}

#[test]
fn reorder_memory_is_bounded_by_the_window_when_one_frame_is_stuck() {
    // Frame 0 takes long in one worker while the other worker races ahead. Without the credit window
    // the reorder buffer would hold every frame the other worker finishes.
    let live = Arc::new(AtomicI64::new(0));
    let peak = Arc::new(AtomicI64::new(0));
    let (l2, p2) = (live.clone(), peak.clone());
    let mut i = 0u32;
    let source = source_fn(None, move || {
        if i == 2000 {
            return Ok(None);
        }
        i += 1;
        Ok(Some((FrameMeta::new(0, i - 1, 0.0), (i - 1, Counted::new(&l2, &p2)))))
    });
    let graph = Graph::source("make", source)
        .transform(Spec::new("work").workers(2).capacity(1), |_| {
            transform_fn(|_, (i, c): (u32, Counted)| {
                if i == 0 {
                    std::thread::sleep(Duration::from_millis(200));
                }
                Ok((i, c))
            })
        })
        .sink(
            SinkSpec::new("out").capacity(1),
            sink_fn(|_, _: &(u32, Counted)| Ok(())),
        )
        .max_in_flight(6)
        .build()
        .unwrap();
    assert_eq!(graph.max_in_flight(), 6);
    graph.run().unwrap();
    let peak = peak.load(Ordering::SeqCst);
    assert!(peak <= 6, "peak {peak} live frames above the window of 6");
}

#[test]
fn first_error_stops_an_endless_graph_naming_stage_and_frame() {
    let (rec, sink) = recorder(Duration::ZERO);
    let graph = Graph::source("endless", endless_source())
        .transform(Spec::new("ok").workers(2), |_| transform_fn(|_, x: u64| Ok(x)))
        .transform(Spec::new("level 2").workers(3), |_| {
            transform_fn(|m: &FrameMeta, x: u64| {
                if m.frame == 57 {
                    Err(StageError::new("latent has NaN"))
                } else {
                    Ok(x)
                }
            })
        })
        .sink(SinkSpec::new("usd"), sink)
        .build()
        .unwrap();
    let t0 = Instant::now();
    let err = graph.run().unwrap_err();
    assert!(t0.elapsed() < Duration::from_secs(5), "took {:?} to stop", t0.elapsed());
    assert_eq!(err.stage(), Some("level 2"));
    assert_eq!(err.frame().map(|f| f.frame), Some(57));
    let text = err.to_string();
    assert!(
        text.contains("level 2") && text.contains("frame 57") && text.contains("latent has NaN"),
        "{text}"
    );
    assert!(
        rec.aborted.load(Ordering::SeqCst),
        "sink not told to discard partial output"
    );
    assert!(!rec.finished.load(Ordering::SeqCst), "sink finished a failed run");
    assert!(rec.seen.lock().unwrap().iter().all(|(m, _)| m.frame < 57));
}

#[test]
fn a_panic_becomes_an_error_never_a_hang() {
    let (rec, sink) = recorder(Duration::ZERO);
    let graph = Graph::source("endless", endless_source())
        .transform(Spec::new("boom").workers(2), |_| {
            transform_fn(|m: &FrameMeta, x: u64| {
                if m.frame == 9 {
                    panic!("index out of range at vertex 12");
                }
                Ok(x)
            })
        })
        .sink(SinkSpec::new("out"), sink)
        .build()
        .unwrap();
    match graph.run() {
        Err(PipelineError::Panic { stage, frame, message }) => {
            assert_eq!(stage, "boom");
            assert_eq!(frame.map(|f| f.frame), Some(9));
            assert!(message.contains("vertex 12"), "{message}");
        }
        other => panic!("expected a panic error, got {other:?}"),
    }
    assert!(rec.aborted.load(Ordering::SeqCst));
}

#[test]
fn errors_in_source_sink_and_finish_are_reported_by_stage() {
    // Source error.
    let mut i = 0;
    let source = source_fn(None, move || {
        i += 1;
        if i == 5 {
            Err(StageError::new("truncated file walk.bvh at frame 4"))
        } else {
            Ok(Some((FrameMeta::new(0, i, 0.0), 0u64)))
        }
    });
    let (rec, sink) = recorder(Duration::ZERO);
    let err = Graph::source("read", source)
        .sink(SinkSpec::new("out"), sink)
        .build()
        .unwrap()
        .run()
        .unwrap_err();
    assert_eq!(err.stage(), Some("read"));
    assert!(err.to_string().contains("walk.bvh"));
    assert!(rec.aborted.load(Ordering::SeqCst));

    // Sink write error: the other sink is told to abort too.
    let (rec_a, mut failing) = recorder(Duration::ZERO);
    failing.fail_at = Some(20);
    let (rec_b, other) = recorder(Duration::ZERO);
    let err = Graph::source("read", counting_source(100, 1))
        .sink(SinkSpec::new("pc2"), failing)
        .sink(SinkSpec::new("glb"), other)
        .build()
        .unwrap()
        .run()
        .unwrap_err();
    assert_eq!(err.stage(), Some("pc2"));
    assert_eq!(err.frame().map(|f| f.frame), Some(20));
    assert!(rec_a.aborted.load(Ordering::SeqCst) && rec_b.aborted.load(Ordering::SeqCst));

    // Finish error.
    struct BadFinish;
    impl Sink for BadFinish {
        type In = u64;
        fn write(&mut self, _: &FrameMeta, _: &u64) -> Result<(), StageError> {
            Ok(())
        }
        fn finish(&mut self) -> Result<(), StageError> {
            Err(StageError::new("rename failed"))
        }
    }
    let err = Graph::source("read", counting_source(10, 1))
        .sink(SinkSpec::new("usd"), BadFinish)
        .build()
        .unwrap()
        .run()
        .unwrap_err();
    assert_eq!(err.stage(), Some("usd"));
    assert!(err.frame().is_none());
}

/// Errors that a cancel causes (a stage that gives up once it sees the token) are consequences, not
/// the cause: the run reports the cancel, never one of them.
#[test]
fn errors_after_a_cancel_are_not_reported_as_its_cause() {
    let cancel = CancelToken::new();
    let (c1, c2) = (cancel.clone(), cancel.clone());
    let mut i = 0u64;
    let source = source_fn(None, move || {
        i += 1;
        if i == 20 {
            c1.cancel();
        }
        Ok(Some((FrameMeta::new(0, (i - 1) as u32, 0.0), i)))
    });
    let graph = Graph::source("make", source)
        .transform(Spec::new("gives up").workers(2), move |_| {
            let c = c2.clone();
            transform_fn(move |_, x: u64| {
                if c.is_cancelled() {
                    Err(StageError::new("interrupted"))
                } else {
                    Ok(x)
                }
            })
        })
        .sink(SinkSpec::new("out"), sink_fn(|_, _: &u64| Ok(())))
        .build()
        .unwrap();
    let err = graph.run_with(&cancel, |_| {}).unwrap_err();
    assert!(matches!(err, PipelineError::Cancelled), "{err}");
}

#[test]
fn cancel_token_stops_a_blocked_graph_and_sinks_discard() {
    let (rec, sink) = recorder(Duration::from_millis(2));
    let graph = Graph::source("endless", endless_source())
        .transform(Spec::new("t").workers(2), |_| transform_fn(|_, x: u64| Ok(x)))
        .sink(SinkSpec::new("slow"), sink)
        .build()
        .unwrap();
    let cancel = CancelToken::new();
    let c2 = cancel.clone();
    let canceller = std::thread::spawn(move || {
        std::thread::sleep(Duration::from_millis(100));
        c2.cancel();
        Instant::now()
    });
    let err = graph.run_with(&cancel, |_| {}).unwrap_err();
    let stopped = Instant::now();
    let cancelled_at = canceller.join().unwrap();
    assert!(matches!(err, PipelineError::Cancelled), "{err:?}");
    assert!(
        stopped.duration_since(cancelled_at) < Duration::from_millis(500),
        "slow to stop"
    );
    assert!(rec.aborted.load(Ordering::SeqCst) && !rec.finished.load(Ordering::SeqCst));
    assert!(!rec.seen.lock().unwrap().is_empty());
}

#[test]
fn out_of_order_source_and_bad_specs_are_rejected() {
    let mut frames = vec![(0u32, 0u32), (0, 1), (1, 0), (0, 5)].into_iter();
    let source = source_fn(None, move || {
        Ok(frames.next().map(|(s, f)| (FrameMeta::new(s, f, 0.0), 0u64)))
    });
    let (_, sink) = recorder(Duration::ZERO);
    let err = Graph::source("read", source)
        .sink(SinkSpec::new("out"), sink)
        .build()
        .unwrap()
        .run()
        .unwrap_err();
    assert!(
        err.to_string().contains("sequence 0 frame 5 after sequence 1 frame 0"),
        "{err}"
    );

    let (_, sink) = recorder(Duration::ZERO);
    let built = Graph::source("read", counting_source(1, 1))
        .transform(Spec::new("none").workers(0), |_| transform_fn(|_, x: u64| Ok(x)))
        .sink(SinkSpec::new("out").capacity(0), sink)
        .build();
    let err = built.err().expect("a graph with 0 workers must not build");
    assert!(
        err.to_string().contains("'none' has 0 workers") && err.to_string().contains("capacity 0"),
        "{err}"
    );
}

#[test]
fn fan_out_shares_one_payload_between_sinks() {
    let addrs: Vec<Arc<Mutex<Vec<usize>>>> = (0..3).map(|_| Arc::new(Mutex::new(Vec::new()))).collect();
    let source = {
        let mut i = 0u32;
        source_fn(Some(50), move || {
            i += 1;
            Ok((i <= 50).then(|| (FrameMeta::new(0, i - 1, 0.0), vec![i as f32; 1000])))
        })
    };
    let address_sink = |a: &Arc<Mutex<Vec<usize>>>| {
        let a = a.clone();
        sink_fn(move |_, v: &Vec<f32>| {
            a.lock().unwrap().push(v.as_ptr() as usize);
            Ok(())
        })
    };
    let mut set = Graph::source("read", source)
        .transform(Spec::new("scale").workers(2), |_| {
            transform_fn(|_, mut v: Vec<f32>| {
                v.iter_mut().for_each(|x| *x *= 2.0);
                Ok(v)
            })
        })
        .sink(SinkSpec::new("s0"), address_sink(&addrs[0]));
    for (k, a) in addrs.iter().enumerate().skip(1) {
        set = set.sink(SinkSpec::new(format!("s{k}")), address_sink(a));
    }
    set.build().unwrap().run().unwrap();
    let first = addrs[0].lock().unwrap().clone();
    assert_eq!(first.len(), 50);
    for a in &addrs[1..] {
        assert_eq!(
            *a.lock().unwrap(),
            first,
            "sinks saw different buffers: the payload was copied"
        );
    }
}

#[test]
fn metrics_count_frames_and_name_the_slowest_stage() {
    let (_, sink) = recorder(Duration::ZERO);
    let snapshots = AtomicU64::new(0);
    let graph = Graph::source("read", counting_source(60, 2))
        .transform(Spec::new("cheap").workers(1), |_| transform_fn(|_, x: u64| Ok(x)))
        .transform(Spec::new("heavy").workers(2), |_| {
            transform_fn(|_, x: u64| {
                std::thread::sleep(Duration::from_millis(3));
                Ok(x)
            })
        })
        .sink(SinkSpec::new("out"), sink)
        .build()
        .unwrap()
        .progress_interval(Duration::from_millis(10));
    let report = graph.run_with(&CancelToken::new(), |s| {
        assert!(s.frames_done <= 60 && s.total_frames == Some(60));
        snapshots.fetch_add(1, Ordering::Relaxed);
    });
    let report = report.unwrap();
    assert!(
        snapshots.load(Ordering::Relaxed) >= 3,
        "progress was not reported while running"
    );
    for s in &report.stages {
        assert_eq!((s.frames_in, s.frames_out), (60, 60), "{}", s.name);
    }
    let heavy = report.stages.iter().find(|s| s.name == "heavy").unwrap();
    assert!(
        heavy.busy >= Duration::from_millis(170),
        "busy {:?} below 60 × 3 ms",
        heavy.busy
    );
    assert_eq!(report.bottleneck().unwrap().name, "heavy");
    // Both of its workers sleep through every frame while the rest is instant: busy most of the run
    // (the share of workers × wall; a stage idle half the time would read 0.5).
    assert!(
        heavy.utilisation > 0.6 && heavy.utilisation <= 1.0,
        "heavy utilisation {} (busy {:?})",
        heavy.utilisation,
        heavy.busy
    );
    let cheap = report.stages.iter().find(|s| s.name == "cheap").unwrap();
    assert!(cheap.blocked_out > Duration::ZERO || cheap.blocked_in > Duration::ZERO);
    let table = report.to_string();
    assert!(table.contains("bottleneck: 'heavy'"), "{table}");
}

/// `frames_done` mid-run is the slowest sink's count, not a source's or a transform's: a sink held
/// at its sixth frame until the progress callback has seen it there (and the stages before it past
/// it) makes the snapshot deterministic without timing.
#[test]
fn progress_mid_run_counts_the_frames_the_slowest_sink_has_written() {
    const HELD: u64 = 5;
    let release = Arc::new(AtomicBool::new(false));
    let r2 = release.clone();
    let held = sink_fn(move |_, x: &u64| {
        if *x == HELD {
            let deadline = Instant::now() + Duration::from_secs(10);
            while !r2.load(Ordering::SeqCst) && Instant::now() < deadline {
                std::thread::sleep(Duration::from_millis(1));
            }
        }
        Ok(())
    });
    let graph = Graph::source("read", counting_source(40, 1))
        .transform(Spec::new("work").workers(2).capacity(4), |_| {
            transform_fn(|_, x: u64| Ok(x))
        })
        .sink(
            SinkSpec::new("fast").capacity(8).unordered(),
            sink_fn(|_, _: &u64| Ok(())),
        )
        .sink(SinkSpec::new("held").capacity(2), held)
        .build()
        .unwrap()
        .progress_interval(Duration::from_millis(2));
    let mut seen = None;
    let report = graph.run_with(&CancelToken::new(), |s| {
        let out = |name: &str| s.stages.iter().find(|r| r.name == name).unwrap().frames_out;
        let ahead = ["read", "work", "fast"].iter().all(|n| out(n) > HELD);
        if seen.is_none() && out("held") == HELD && ahead {
            seen = Some((s.frames_done, out("fast")));
            release.store(true, Ordering::SeqCst);
        }
    });
    report.unwrap();
    let (done, fast) = seen.expect("no snapshot caught the held sink with the stages before it ahead");
    assert_eq!(done, HELD, "frames done mid-run (the fast sink had written {fast})");
}

/// One random graph: a chain of transforms and a fan-out of sinks, with an optional injected error.
#[derive(Debug, Clone)]
struct Plan {
    frames: u64,
    sequences: u32,
    source_capacity: usize,
    stages: Vec<(usize, usize, u64)>,
    sinks: Vec<(usize, bool)>,
    fail: Option<(usize, u64)>,
}

fn plan() -> impl Strategy<Value = Plan> {
    (
        0u64..120,
        1u32..4,
        1usize..4,
        proptest::collection::vec((1usize..5, 1usize..6, 0u64..60), 0..4),
        proptest::collection::vec((1usize..5, any::<bool>()), 1..4),
        proptest::option::weighted(0.3, (0usize..4, 0u64..120)),
    )
        .prop_map(|(frames, sequences, source_capacity, stages, sinks, fail)| Plan {
            frames,
            sequences,
            source_capacity,
            fail: fail.filter(|&(s, f)| s < stages.len() && f < frames),
            stages,
            sinks,
        })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]
    #[test]
    fn random_graphs_deliver_every_frame_once_in_order_or_surface_the_error(p in plan()) {
        let mut builder = Graph::source("src", counting_source(p.frames, p.sequences))
            .transform(Spec::new("entry").capacity(p.source_capacity), |_| transform_fn(|_, x: u64| Ok(x)));
        for (k, &(workers, capacity, max_us)) in p.stages.iter().enumerate() {
            let fail = p.fail.filter(|&(s, _)| s == k).map(|(_, f)| f);
            builder = builder.transform(Spec::new(format!("stage{k}")).workers(workers).capacity(capacity), move |_| {
                transform_fn(move |_, x: u64| {
                    std::thread::sleep(jitter(x, k as u64, max_us));
                    if Some(x) == fail { Err(StageError::new("injected")) } else { Ok(x) }
                })
            });
        }
        let mut records = Vec::new();
        let mut sinks = p.sinks.iter().enumerate().map(|(k, &(capacity, ordered))| {
            let (rec, sink) = recorder(Duration::ZERO);
            records.push((rec, ordered));
            let spec = SinkSpec::new(format!("sink{k}")).capacity(capacity);
            (if ordered { spec } else { spec.unordered() }, sink)
        });
        let (spec, sink) = sinks.next().expect("at least one sink");
        let mut set = builder.sink(spec, sink);
        for (spec, sink) in sinks {
            set = set.sink(spec, sink);
        }
        let result = set.build().unwrap().run();
        match p.fail {
            Some((stage, frame)) => {
                let err = result.expect_err("the injected error was swallowed");
                let stage_name = format!("stage{stage}");
                prop_assert_eq!(err.stage(), Some(stage_name.as_str()));
                prop_assert!(err.to_string().contains("injected"));
                let per = p.frames.div_ceil(p.sequences as u64).max(1);
                prop_assert_eq!(err.frame().map(|m| (m.sequence as u64, m.frame as u64)), Some((frame / per, frame % per)));
                for (rec, _) in &records {
                    prop_assert!(rec.aborted.load(Ordering::SeqCst) && !rec.finished.load(Ordering::SeqCst));
                }
            }
            None => {
                let report = result.expect("a graph without an injected error failed");
                prop_assert_eq!(report.frames, p.frames);
                for (rec, ordered) in &records {
                    let seen: Vec<u64> = rec.seen.lock().unwrap().iter().map(|(_, x)| *x).collect();
                    let unique: HashSet<u64> = seen.iter().copied().collect();
                    prop_assert_eq!(seen.len() as u64, p.frames, "a frame was lost or duplicated");
                    prop_assert_eq!(unique.len() as u64, p.frames);
                    if *ordered {
                        prop_assert!(seen.windows(2).all(|w| w[0] < w[1]), "out of order: {:?}", seen);
                    }
                    prop_assert!(rec.finished.load(Ordering::SeqCst));
                }
            }
        }
    }
}

/// A transform that counts its finishes and fails its own when told to.
struct Finishing {
    finished: Arc<AtomicU64>,
    fail: bool,
}

impl Transform for Finishing {
    type In = u64;
    type Out = u64;
    fn apply(&mut self, _: &FrameMeta, x: u64) -> Result<u64, StageError> {
        Ok(x)
    }
    fn finish(&mut self) -> Result<(), StageError> {
        self.finished.fetch_add(1, Ordering::SeqCst);
        if self.fail {
            return Err(StageError::new("plugin exited with status 3"));
        }
        Ok(())
    }
}

#[test]
fn every_transform_worker_finishes_once_at_the_end_and_its_error_fails_the_run() {
    for fail in [false, true] {
        let finished = Arc::new(AtomicU64::new(0));
        let f2 = finished.clone();
        let (record, sink) = recorder(Duration::ZERO);
        let graph = Graph::source("read", counting_source(50, 2))
            .transform(Spec::new("plugin").workers(3), move |_| Finishing {
                finished: f2.clone(),
                fail,
            })
            .sink(SinkSpec::new("out"), sink)
            .build()
            .unwrap();
        let result = graph.run();
        // One finish per worker; after a failed one the others see the run failed and skip theirs.
        let n = finished.load(Ordering::SeqCst);
        assert!(
            if fail { (1..=3).contains(&n) } else { n == 3 },
            "fail = {fail}: {n} finishes"
        );
        // Every frame went through a worker before its finish; downstream, a failed finish cancels
        // the run, so the sink may not see the last frames then.
        let seen = record.seen.lock().unwrap().len();
        assert!(
            if fail { seen <= 50 } else { seen == 50 },
            "fail = {fail}: the sink saw {seen}"
        );
        match (fail, result) {
            (false, Ok(_)) => {}
            (true, Err(e)) => assert!(
                e.to_string().contains("plugin") && e.to_string().contains("status 3"),
                "{e}"
            ),
            (_, r) => panic!("fail = {fail}: {:?}", r.map(|_| ())),
        }
    }
    // A cancelled run does not finish its transforms.
    let finished = Arc::new(AtomicU64::new(0));
    let f2 = finished.clone();
    let (_, sink) = recorder(Duration::ZERO);
    let graph = Graph::source("endless", endless_source())
        .transform(Spec::new("plugin"), move |_| Finishing {
            finished: f2.clone(),
            fail: false,
        })
        .sink(SinkSpec::new("out"), sink)
        .build()
        .unwrap();
    let cancel = CancelToken::new();
    let c2 = cancel.clone();
    std::thread::spawn(move || {
        std::thread::sleep(Duration::from_millis(50));
        c2.cancel();
    });
    assert!(graph.run_with(&cancel, |_| {}).is_err(), "a cancelled run is an error");
    assert_eq!(finished.load(Ordering::SeqCst), 0, "no finish after a cancel");
}
