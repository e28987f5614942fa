//! Default body load time (target: under 200 ms): parsing the embedded `.dbody` bytes, reading the
//! file from disk, and one pose (shape + FK + LBS) for scale.

use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use drape_body::default_body::{DEFAULT_BODY, default_body};
use drape_body::skin::BodyPose;

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("default_body");
    g.sample_size(20);
    g.bench_function("parse embedded", |b| b.iter(|| default_body().unwrap()));
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../samples/body/default.dbody");
    g.bench_function("read file", |b| b.iter(|| drape_body::file::read(&path).unwrap()));
    let m = default_body().unwrap();
    let pose = BodyPose::rest(m.num_joints());
    let betas = vec![0.5; m.num_betas];
    g.bench_function("pose (shape + FK + LBS)", |b| b.iter(|| m.pose(&betas, &pose)));
    g.finish();
    println!(
        "default body: {} bytes, {} vertices, {} joints",
        DEFAULT_BODY.len(),
        m.num_vertices(),
        m.num_joints()
    );
}

criterion_group!(benches, bench);
criterion_main!(benches);
