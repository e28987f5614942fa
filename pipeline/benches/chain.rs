//! Per-message overhead of the runtime: a chain of 6 stages (source, 4 one-worker transforms, sink)
//! moving a small payload. Target (issue 2): under 5 µs per message per stage on the 2-core CI box.
//!
//! `cargo bench -p drape-pipeline --bench chain` — criterion reports time per message through the
//! whole chain; divide by 6 for the per-stage figure (printed at the end as well).

use std::time::{Duration, Instant};

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use drape_pipeline::{FrameMeta, Graph, SinkSpec, Spec, sink_fn, source_fn, transform_fn};

const STAGES: u64 = 6;

fn run_chain(messages: u64, capacity: usize) -> Duration {
    let mut i = 0u64;
    let source = source_fn(Some(messages), move || {
        i += 1;
        Ok((i <= messages).then(|| (FrameMeta::new(0, (i - 1) as u32, 0.0), i)))
    });
    let mut builder = Graph::source("source", source);
    for k in 0..4 {
        builder = builder.transform(Spec::new(format!("t{k}")).capacity(capacity), |_| {
            transform_fn(|_, x: u64| Ok(x.wrapping_add(1)))
        });
    }
    let graph = builder
        .sink(SinkSpec::new("sink").capacity(capacity), sink_fn(|_, _: &u64| Ok(())))
        .build()
        .unwrap();
    let t0 = Instant::now();
    graph.run().unwrap();
    t0.elapsed()
}

fn bench(c: &mut Criterion) {
    let messages = 20_000u64;
    let mut group = c.benchmark_group("chain6");
    group.throughput(Throughput::Elements(messages));
    group.sample_size(20);
    for capacity in [4usize, 64] {
        group.bench_function(format!("capacity{capacity}"), |b| {
            b.iter_custom(|iters| (0..iters).map(|_| run_chain(messages, capacity)).sum())
        });
    }
    group.finish();

    // A plain table for the closing note: µs per message per stage, median of 7 runs.
    println!("\ncapacity  µs/message (whole chain)  µs/message/stage");
    for capacity in [4usize, 64] {
        let mut runs: Vec<f64> = (0..7)
            .map(|_| run_chain(messages, capacity).as_secs_f64() * 1e6 / messages as f64)
            .collect();
        runs.sort_by(f64::total_cmp);
        let per_message = runs[3];
        println!(
            "{capacity:>8}  {per_message:>24.3}  {:>16.3}",
            per_message / STAGES as f64
        );
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
