//! Benchmark placeholder being written (see notes/formats-perf.md).
fn main() {}
