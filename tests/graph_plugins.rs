//! Graph files and external-process stages (issue 16 §2): the shipped default graph writes the bytes
//! the flags write; a Python plugin (samples/plugins/smooth.py over the drape-plugin protocol) runs as
//! a stage, identity when told to do nothing and equal to an independent Laplacian smoothing here;
//! and a plugin that crashes, hangs, answers badly or cannot start stops the run with an error naming
//! the stage, the frame and its stderr, leaving no output file.

mod common;

use std::path::{Path, PathBuf};

use common::{drape, motion, ok, python, read_pc2, repo, tree};
use drape_stages::body::garment::mesh::read_obj_mesh;

fn graph(dir: &Path, process: &str, post: &str) -> PathBuf {
    let p = dir.join("graph.toml");
    std::fs::write(
        &p,
        format!(
            "version = 1\n[[stages]]\nkind = \"pose\"\n[[stages]]\nkind = \"skin\"\n{process}\n\
             [[stages]]\nkind = \"post\"\n{post}\n"
        ),
    )
    .unwrap();
    p
}

fn process(name: &str, args: &[&str], extra: &str) -> String {
    let cmd: Vec<String> = std::iter::once(python().display().to_string())
        .chain(args.iter().map(|s| s.to_string()))
        .collect();
    format!("[[stages]]\nkind = \"process\"\nname = \"{name}\"\ncommand = {cmd:?}\n{extra}\n")
}

fn run_walk(graph: Option<&Path>, outs: &[PathBuf], extra: &[&str]) -> std::process::Output {
    let mut c = drape();
    c.args(["run", "--quiet", "--garment", "shorts", "--frames", "0..12"])
        .arg("--motion")
        .arg(motion("walk"))
        .args(extra);
    if let Some(g) = graph {
        c.arg("--config").arg(g);
    } else {
        c.arg("--baseline");
    }
    for o in outs {
        c.arg("--out").arg(o);
    }
    c.output().unwrap()
}

#[test]
fn the_shipped_graph_file_writes_the_bytes_of_the_flags() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let shipped = repo().join("samples/graphs/drape.toml");
    let check = ok(drape().args(["graph", "check"]).arg(&shipped));
    let text = String::from_utf8_lossy(&check.stdout);
    for want in [
        "pose       2 workers",
        "encode     2 workers",
        "post       2 workers, push-out to 4 mm",
    ] {
        assert!(text.contains(want), "{want}: {text}");
    }
    // With the shipped model (trousers: the model drapes them, the network stages run).
    for (name, with_graph) in [("flags", false), ("graph", true)] {
        let mut c = drape();
        c.args(["run", "--quiet", "--garment", "trousers", "--frames", "0..6"])
            .arg("--motion")
            .arg(motion("walk"))
            .arg("--out")
            .arg(d.join(format!("{name}.usda")))
            .arg("--out")
            .arg(d.join(format!("{name}.pc2")));
        if with_graph {
            c.arg("--config").arg(&shipped);
        }
        ok(&mut c);
    }
    assert_eq!(
        std::fs::read(d.join("flags.pc2")).unwrap(),
        std::fs::read(d.join("graph.pc2")).unwrap()
    );
    let usd = |n: &str| std::fs::read_to_string(d.join(n)).unwrap();
    assert_eq!(usd("flags.usda"), usd("graph.usda"));
    // A stage setting is the graph file's: the flag that would set it too is refused.
    let out = drape()
        .args(["run", "--garment", "shorts", "--push-out-mm", "2", "--config"])
        .arg(&shipped)
        .arg("--motion")
        .arg(motion("walk"))
        .arg("--out")
        .arg(d.join("x.pc2"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2), "{}", String::from_utf8_lossy(&out.stderr));
}

/// One Laplacian step, p + s (mean of the edge neighbours − p), written here from the faces.
fn laplacian(points: &[[f32; 3]], faces: &[[u32; 3]], s: f64) -> Vec<[f32; 3]> {
    let mut nb: Vec<std::collections::BTreeSet<usize>> = vec![Default::default(); points.len()];
    for f in faces {
        for k in 0..3 {
            let (a, b) = (f[k] as usize, f[(k + 1) % 3] as usize);
            nb[a].insert(b);
            nb[b].insert(a);
        }
    }
    points
        .iter()
        .enumerate()
        .map(|(i, p)| {
            if nb[i].is_empty() {
                return *p;
            }
            std::array::from_fn(|k| {
                let mean = nb[i].iter().map(|&j| points[j][k] as f64).sum::<f64>() / nb[i].len() as f64;
                (p[k] as f64 + s * (mean - p[k] as f64)) as f32
            })
        })
        .collect()
}

#[test]
fn a_python_smoothing_stage_is_identity_at_zero_and_a_laplacian_step_otherwise() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let smooth = repo().join("samples/plugins/smooth.py");
    let smooth = smooth.to_str().unwrap();
    // No plugin, push-out off: the skinned garment, and its faces from the OBJ output.
    let plain = graph(d, "", "push_out = false");
    let out = run_walk(Some(&plain), &[d.join("plain.pc2"), d.join("plain.obj")], &[]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let faces = read_obj_mesh(&d.join("plain/plain.0000.obj")).unwrap().faces;
    let before = read_pc2(&d.join("plain.pc2"));
    // Strength 0: the plugin hands back the same floats, so the cache is the same bytes.
    let g = graph(
        d,
        &process("smooth", &[smooth, "--strength", "0"], "workers = 2"),
        "push_out = false",
    );
    let out = run_walk(Some(&g), &[d.join("zero.pc2")], &[]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(
        std::fs::read(d.join("plain.pc2")).unwrap(),
        std::fs::read(d.join("zero.pc2")).unwrap()
    );
    // Strength 0.5: one Laplacian step of the skinned garment, computed here independently.
    let g = graph(
        d,
        &process("smooth", &[smooth, "--strength", "0.5"], ""),
        "push_out = false",
    );
    let out = run_walk(Some(&g), &[d.join("half.pc2")], &[]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let after = read_pc2(&d.join("half.pc2"));
    let mut moved = 0.0f32;
    for (f, (b, a)) in before.iter().zip(&after).enumerate() {
        let want = laplacian(b, &faces, 0.5);
        for (i, (w, got)) in want.iter().zip(a).enumerate() {
            let e = (0..3).map(|k| (w[k] - got[k]).abs()).fold(0.0, f32::max);
            assert!(e < 1e-6, "frame {f} vertex {i}: {got:?} against {w:?}");
            moved = moved.max((0..3).map(|k| (b[i][k] - got[k]).abs()).fold(0.0, f32::max));
        }
    }
    assert!(moved > 1e-3, "smoothing moved nothing ({moved} m)");
}

#[test]
fn a_broken_plugin_stops_the_run_naming_stage_frame_and_stderr_and_leaves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let helper = repo().join("samples/plugins");
    // (script body after `for seq, frame in frames():`, graph extras, words the error must hold)
    let cases: [(&str, &str, &str, &[&str]); 6] = [
        (
            "crash",
            "    if frame.frame == 5:\n        print('boom: out of wind', file=sys.stderr); sys.exit(3)\n    frame.answer(frame.garment)",
            "",
            &["`crash`", "frame 5", "boom: out of wind", "exit status: 3"],
        ),
        (
            "hang",
            "    if frame.frame == 2:\n        print('thinking', file=sys.stderr, flush=True); time.sleep(30)\n    frame.answer(frame.garment)",
            "timeout_s = 1",
            &["`hang`", "frame 2", "no answer within 1 s", "thinking"],
        ),
        (
            "shape",
            "    frame.answer(frame.garment[:10])",
            "",
            &["`shape`", "frame ", "shape"],
        ),
        (
            "chatty",
            "    print('hello from the plugin'); sys.stdout.flush()",
            "",
            &["`chatty`", "frame ", "stdout"],
        ),
        (
            "nan",
            "    g = frame.garment.copy(); g[3, 1] = float('nan'); frame.answer(g)",
            "",
            &["`nan`", "frame ", "point 3", "not finite"],
        ),
        (
            "late",
            "    frame.answer(frame.garment)\nsys.exit(4)",
            "",
            &["`late`", "after the last frame", "exit status: 4"],
        ),
    ];
    for (name, body, extra, words) in cases {
        let script = d.join(format!("{name}.py"));
        std::fs::write(
            &script,
            format!(
                "import sys, time\nsys.path.insert(0, {:?})\nimport drape_plugin\n\
                 for seq, frame in drape_plugin.frames():\n{body}\n",
                helper.display()
            ),
        )
        .unwrap();
        let out_dir = d.join(format!("out-{name}"));
        let g = graph(d, &process(name, &[script.to_str().unwrap()], extra), "");
        let out = run_walk(Some(&g), &[out_dir.join("w.pc2"), out_dir.join("w.usda")], &[]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{name}: {err}");
        for w in words {
            assert!(err.contains(w), "{name}: no `{w}` in: {err}");
        }
        if name != "late" {
            // A plugin that fails mid-run leaves no output (a late exit comes after the outputs).
            assert!(tree(&out_dir).is_empty(), "{name} left {:?}", tree(&out_dir));
        }
    }
    // A program that does not exist.
    let g = graph(
        d,
        "[[stages]]\nkind = \"process\"\nname = \"ghost\"\ncommand = [\"/no/such/program\"]\n",
        "",
    );
    let out = run_walk(Some(&g), &[d.join("ghost/w.pc2")], &[]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("`ghost`") && err.contains("cannot start") && err.contains("/no/such/program"),
        "{err}"
    );
    assert!(tree(&d.join("ghost")).is_empty());
}

/// Ctrl-C while a plugin stalls (it reached frame 2 and sleeps a minute, under a 300-s timeout): the
/// run's cancel ends the wait for its answer at once and kills it; the run exits 130 within seconds,
/// leaving nothing. (Before, the stage waited out the plugin's timeout.)
#[test]
fn ctrl_c_during_a_stalled_plugin_ends_the_run_at_once() {
    use std::time::{Duration, Instant};
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let flag = d.join("stalled");
    let script = d.join("stall.py");
    std::fs::write(
        &script,
        format!(
            "import sys, time, pathlib\nsys.path.insert(0, {:?})\nimport drape_plugin\n\
             for seq, frame in drape_plugin.frames():\n    if frame.frame == 2:\n        \
             pathlib.Path({:?}).touch(); time.sleep(60)\n    frame.answer(frame.garment)\n",
            repo().join("samples/plugins").display(),
            flag.display()
        ),
    )
    .unwrap();
    let g = graph(d, &process("stall", &[script.to_str().unwrap()], "timeout_s = 300"), "");
    let out_dir = d.join("out");
    let mut child = drape()
        .args(["run", "--quiet", "--garment", "shorts", "--frames", "0..12", "--motion"])
        .arg(motion("walk"))
        .arg("--config")
        .arg(&g)
        .arg("--out")
        .arg(out_dir.join("w.pc2"))
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while !flag.exists() {
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "the plugin never reached frame 2"
        );
        assert!(
            child.try_wait().unwrap().is_none(),
            "the run ended before the plugin stalled"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(200));
    std::process::Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    let t1 = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if t1.elapsed() > Duration::from_secs(15) {
            child.kill().ok();
            panic!("still running 15 s after SIGINT: the stage waits out the stalled plugin");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let mut err = String::new();
    std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut err).unwrap();
    assert_eq!(status.code(), Some(130), "{err}");
    assert!(err.contains("cancelled"), "{err}");
    assert!(tree(&out_dir).is_empty(), "left {:?}", tree(&out_dir));
}
