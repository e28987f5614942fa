//! Cheap checks before heavy work, with bounded memory (issue 17 class 5): inputs far larger than
//! their kind can be (sparse files: gigabytes on paper, nothing on disk) are refused from their size
//! before a byte is read, by every command that takes them, naming the file and the limit; nothing is
//! written. The message's size is the file's whole size, so it came from the metadata (a read stopped
//! at the limit would say the limit). (A 1 GB sparse `.obj` was read whole before "no triangles".)

mod common;

use common::{drape, motion, tree};

fn sparse(path: &std::path::Path, bytes: u64) {
    std::fs::File::create(path).unwrap().set_len(bytes).unwrap();
}

#[test]
fn oversized_inputs_are_refused_from_their_size_by_every_command() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (obj, bvh, npz, job, graph) = (
        d.join("huge.obj"),
        d.join("huge.bvh"),
        d.join("huge.npz"),
        d.join("huge.toml"),
        d.join("huge-graph.toml"),
    );
    sparse(&obj, 1 << 30);
    sparse(&bvh, 2 << 30);
    sparse(&npz, 3 << 30);
    sparse(&job, 1 << 30);
    sparse(&graph, 1 << 30);
    let out = d.join("out");
    std::fs::create_dir(&out).unwrap(); // garment fit writes into an existing folder only
    let s = |p: &std::path::Path| p.to_str().unwrap().to_string();
    let walk = s(&motion("walk"));
    let cases: Vec<(Vec<String>, &str, &str)> = vec![
        (
            vec![
                "run".into(),
                "--baseline".into(),
                "--garment".into(),
                s(&obj),
                "--motion".into(),
                walk.clone(),
                "--out".into(),
                s(&out.join("a.pc2")),
            ],
            "huge.obj",
            "1.0 GiB is more than the 512.0 MiB",
        ),
        (
            vec![
                "run".into(),
                "--baseline".into(),
                "--garment".into(),
                "shorts".into(),
                "--motion".into(),
                s(&bvh),
                "--out".into(),
                s(&out.join("b.pc2")),
            ],
            "huge.bvh",
            "2.0 GiB is more than the 1.0 GiB a motion file may be",
        ),
        (
            vec![
                "body".into(),
                "pose".into(),
                "--motion".into(),
                s(&npz),
                "--out".into(),
                s(&out.join("c.pc2")),
            ],
            "huge.npz",
            "3.0 GiB is more than",
        ),
        (
            vec![
                "simulate".into(),
                "--garment".into(),
                "shorts".into(),
                "--motion".into(),
                s(&bvh),
                "--out".into(),
                s(&out.join("d.pc2")),
            ],
            "huge.bvh",
            "more than the 1.0 GiB",
        ),
        (
            vec![
                "garment".into(),
                "fit".into(),
                s(&obj),
                "--out".into(),
                s(&out.join("e.obj")),
            ],
            "huge.obj",
            "512.0 MiB",
        ),
        (vec!["batch".into(), s(&job)], "huge.toml", "a job file may be"),
        (
            vec![
                "run".into(),
                "--config".into(),
                s(&graph),
                "--garment".into(),
                "shorts".into(),
                "--motion".into(),
                walk.clone(),
                "--out".into(),
                s(&out.join("f.pc2")),
            ],
            "huge-graph.toml",
            "a graph file may be",
        ),
        (
            vec!["graph".into(), "check".into(), s(&graph)],
            "huge-graph.toml",
            "64.0 MiB",
        ),
    ];
    for (args, file, why) in cases {
        let o = drape().args(&args).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{args:?}: {err}");
        assert!(err.contains(file) && err.contains(why), "{args:?}: {err}");
        assert!(tree(&out).is_empty(), "{args:?} wrote {:?}", tree(&out));
    }
}
