//! Issue 17's hostile-input matrix: every command that reads a file driven with that file cut short
//! and damaged, hostile names and paths, out-of-range settings, missing inputs, a full disk and
//! signals at random moments. Each case asserts the exit status, that the message names the file or
//! flag (and, where one exists, the reason), that nothing panicked, and that its output folder holds
//! nothing afterwards (or, for a run that ended before its signal, only complete files).
//!
//! Every test prints its table of classes and cases (`cargo test --test hostile -- --nocapture`).
//! Oversized inputs (class 5) are `tests/oversized_inputs.rs`; the readers' own proptest fuzzing is
//! `formats/tests/motion_fuzz.rs`.

mod common;

use std::collections::BTreeMap;
use std::ffi::OsString;
use std::io::{Cursor, Read as _};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::{drape, motion, ok, repo};
use drape_stages::formats::motion::{bvh, mat5, read_motion};
use drape_stages::formats::npz::NpzWriter;

/// One command line and what it must do.
struct Case {
    class: &'static str,
    name: String,
    args: Vec<OsString>,
    /// Every one must be in the message (the exit status is 1).
    says: Vec<String>,
    /// The folder the case writes in (`$O/out`): empty afterwards.
    out: PathBuf,
    /// Files that must be as they were (inputs an output would have replaced).
    keep: Vec<(PathBuf, Vec<u8>)>,
}

/// The cases, each with a folder of its own: `$O` in a command line; the case writes under `$O/out`
/// and may keep its inputs beside it.
struct Matrix {
    root: PathBuf,
    cases: Vec<Case>,
}

/// A command line from a template: whitespace-separated words, where `$NAME` or `$NAME/rest` is the
/// path `vars` names (joined with the rest), so paths with spaces stay one argument.
fn line(template: &str, vars: &[(&str, &Path)]) -> Vec<OsString> {
    template
        .split_whitespace()
        .map(|w| match w.strip_prefix('$') {
            Some(v) => {
                let (name, rest) = v.split_once('/').unwrap_or((v, ""));
                let (_, p) = vars
                    .iter()
                    .find(|(n, _)| *n == name)
                    .unwrap_or_else(|| panic!("no ${name}"));
                if rest.is_empty() {
                    p.as_os_str().to_os_string()
                } else {
                    p.join(rest).into_os_string()
                }
            }
            None => w.into(),
        })
        .collect()
}

impl Matrix {
    fn new(root: &Path) -> Matrix {
        Matrix {
            root: root.join("cases"),
            cases: Vec::new(),
        }
    }

    /// The next case's folder (`$O`).
    fn dir(&self) -> PathBuf {
        let d = self.root.join(format!("{:03}", self.cases.len()));
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    /// A case: `drape --quiet` + the template, with `$O` its folder and `$W` the sample walk besides
    /// `vars`; it must fail (status 1) with every one of `says` in the message.
    fn add(
        &mut self,
        class: &'static str,
        name: impl Into<String>,
        template: &str,
        vars: &[(&str, &Path)],
        says: &[&str],
    ) {
        let o = self.dir();
        let walk = motion("walk");
        let mut all: Vec<(&str, &Path)> = vec![("O", &o), ("W", &walk)];
        all.extend_from_slice(vars);
        let mut args: Vec<OsString> = vec!["--quiet".into()];
        args.extend(line(template, &all));
        self.cases.push(Case {
            class,
            name: name.into(),
            args,
            says: says.iter().map(|s| s.to_string()).collect(),
            out: o.join("out"),
            keep: Vec::new(),
        });
    }

    /// The last case must leave `files` as they are now.
    fn keeping(&mut self, files: &[&Path]) {
        let c = self.cases.last_mut().unwrap();
        c.keep = files
            .iter()
            .map(|f| (f.to_path_buf(), std::fs::read(f).unwrap()))
            .collect();
    }
}

/// Runs a command at most `limit`; its status (None: killed for hanging), stdout and stderr.
fn run_limited(cmd: &mut Command, limit: Duration) -> (Option<i32>, String, String) {
    let mut child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn drape");
    let (mut so, mut se) = (child.stdout.take().unwrap(), child.stderr.take().unwrap());
    let out = std::thread::spawn(move || {
        let mut s = String::new();
        so.read_to_string(&mut s).ok();
        s
    });
    let err = std::thread::spawn(move || {
        let mut s = String::new();
        se.read_to_string(&mut s).ok();
        s
    });
    let t0 = Instant::now();
    let status = loop {
        if let Some(st) = child.try_wait().unwrap() {
            break st.code();
        }
        if t0.elapsed() > limit {
            child.kill().ok();
            child.wait().ok();
            break None;
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    (status, out.join().unwrap(), err.join().unwrap())
}

/// Everything under `dir` (relative paths), sorted.
fn listing(dir: &Path) -> Vec<String> {
    let mut v = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).into_iter().flatten().flatten() {
            let p = e.path();
            v.push(p.strip_prefix(dir).unwrap().display().to_string());
            if p.is_dir() {
                stack.push(p);
            }
        }
    }
    v.sort();
    v
}

/// Cases per class and how many behaved: printed as a table, then the test fails listing the others.
#[derive(Default)]
struct Tally {
    table: BTreeMap<String, (usize, usize)>,
    bad: Vec<String>,
}

impl Tally {
    fn record(&mut self, class: &str, case: &str, verdict: Result<(), String>) {
        let e = self.table.entry(class.to_string()).or_default();
        e.0 += 1;
        match verdict {
            Ok(()) => e.1 += 1,
            Err(why) => self.bad.push(format!("[{class}] {case}: {why}")),
        }
    }

    fn finish(self, title: &str) {
        println!("{title}\n| class | cases | as expected |\n|---|---|---|");
        for (class, (n, good)) in &self.table {
            println!("| {class} | {n} | {good} |");
        }
        let n: usize = self.table.values().map(|(n, _)| n).sum();
        assert!(
            self.bad.is_empty(),
            "{} of {n} cases misbehaved:\n{}",
            self.bad.len(),
            self.bad.join("\n")
        );
    }
}

/// Runs every case (two at a time), prints the table per class and panics listing the cases that
/// did not behave.
fn check(matrix: Matrix, title: &str) {
    let cases = matrix.cases;
    let results: Vec<Result<(), String>> = std::thread::scope(|s| {
        let chunks: Vec<&[Case]> = cases.chunks(cases.len().div_ceil(2).max(1)).collect();
        let handles: Vec<_> = chunks
            .into_iter()
            .map(|chunk| s.spawn(move || chunk.iter().map(run_case).collect::<Vec<_>>()))
            .collect();
        handles.into_iter().flat_map(|h| h.join().unwrap()).collect()
    });
    let mut tally = Tally::default();
    for (c, r) in cases.iter().zip(results) {
        tally.record(c.class, &c.name, r);
    }
    tally.finish(title);
}

fn run_case(c: &Case) -> Result<(), String> {
    let mut cmd = drape();
    cmd.args(&c.args);
    let (code, _, stderr) = run_limited(&mut cmd, Duration::from_secs(120));
    let first = stderr.lines().next().unwrap_or("").to_string();
    if code.is_none() {
        return Err("still running after 120 s".into());
    }
    if stderr.contains("panicked") {
        return Err(format!("panicked: {stderr}"));
    }
    if code != Some(1) {
        return Err(format!("exit {code:?}, expected 1: {first}"));
    }
    if let Some(missing) = c.says.iter().find(|s| !stderr.contains(s.as_str())) {
        return Err(format!("message lacks `{missing}`: {stderr}"));
    }
    let left = listing(&c.out);
    if !left.is_empty() {
        return Err(format!("left behind: {left:?}"));
    }
    if let Some((f, _)) = c
        .keep
        .iter()
        .find(|(f, bytes)| std::fs::read(f).ok().as_ref() != Some(bytes))
    {
        return Err(format!("{} was changed", f.display()));
    }
    Ok(())
}

/// `bytes` cut to `pct` percent.
fn cut(bytes: &[u8], pct: usize) -> Vec<u8> {
    bytes[..bytes.len() * pct / 100].to_vec()
}

const CUTS: [usize; 6] = [0, 1, 10, 50, 90, 99];

/// The inputs every class damages: one of each format, made here from the samples.
struct Inputs {
    dir: PathBuf,
    /// (name, bytes) of each motion format.
    motions: Vec<(&'static str, Vec<u8>)>,
    glb: PathBuf,
}

fn inputs(d: &Path) -> Inputs {
    let dir = d.join("inputs");
    std::fs::create_dir_all(&dir).unwrap();
    let walk = read_motion(&motion("walk")).unwrap();
    let glb = dir.join("walk.glb");
    ok(drape()
        .args([
            "--quiet",
            "run",
            "--baseline",
            "--garment",
            "shorts",
            "--with-body",
            "--frames",
            "0..6",
        ])
        .arg("--motion")
        .arg(motion("walk"))
        .arg("--out")
        .arg(&glb));
    // A 3-frame AMASS (SMPL, 72 values a frame) stride and the same poses as a CLOTH3D info.mat.
    let poses: Vec<f64> = (0..72 * 3).map(|k| 0.2 * (k as f64 * 0.7).sin()).collect();
    let mut npz = NpzWriter::new(Cursor::new(Vec::new()));
    npz.array("poses", &[3, 72], &poses).unwrap();
    npz.array("trans", &[3, 3], &[0.0, 0.0, 0.9, 0.0, 0.05, 0.9, 0.0, 0.1, 0.9])
        .unwrap();
    npz.array("betas", &[16], &[0.0f64; 16]).unwrap();
    npz.array("mocap_framerate", &[], &[60.0f64]).unwrap();
    npz.strings("gender", &[], &["neutral"]).unwrap();
    let npz = npz.finish().unwrap().into_inner();
    let mat = mat5::write::mat_file(
        "info",
        &[
            ("poses", mat5::write::double("poses", &[72, 3], &poses)),
            (
                "trans",
                mat5::write::double("trans", &[3, 3], &[0.0, 0.0, 0.0, 0.9, 0.9, 0.9, 0.0, 0.1, 0.2]),
            ),
            ("gender", mat5::write::double("gender", &[1, 1], &[0.0])),
        ],
        true,
    );
    Inputs {
        motions: vec![
            ("walk.txt", std::fs::read(motion("walk")).unwrap()),
            ("walk.bvh", bvh::write(&walk).into_bytes()),
            ("walk.glb", std::fs::read(&glb).unwrap()),
            ("stride.npz", npz),
            ("info.mat", mat),
        ],
        dir,
        glb,
    }
}

fn write(path: &Path, bytes: &[u8]) -> PathBuf {
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(path, bytes).unwrap();
    path.to_path_buf()
}

/// Classes 3, 4 and 6: damaged files of every format, hostile names and paths, out-of-range settings
/// and missing inputs, through every command that takes them.
#[test]
fn every_command_refuses_damaged_files_hostile_paths_and_bad_settings() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let inp = inputs(d);
    let mut m = Matrix::new(d);
    let garments = repo().join("samples/garments");
    let damaged = "6 damaged files";

    // Class 6a: every motion format cut short, through every command that reads a motion.
    for (name, bytes) in &inp.motions {
        for pct in CUTS {
            let f = write(&inp.dir.join(format!("cut{pct}")).join(name), &cut(bytes, pct));
            let v = [("F", f.as_path())];
            let says = [*name];
            let what = |cmd: &str| format!("{cmd}: {name} cut to {pct} %");
            m.add(
                damaged,
                what("run"),
                "run --baseline --garment shorts --motion $F --out $O/out/a.pc2",
                &v,
                &says,
            );
            m.add(
                damaged,
                what("body pose"),
                "body pose --motion $F --out $O/out/a.pc2",
                &v,
                &says,
            );
            let sim = "simulate --garment shorts --frames 0..2 --motion $F --out $O/out/a.pc2";
            m.add(damaged, what("simulate"), sim, &v, &says);
            m.add(
                damaged,
                what("preview"),
                "preview --count 2 --motion $F --out $O/out/a.png",
                &v,
                &says,
            );
        }
    }
    // Poisoned values in a whole file: a NaN and a 10^30 m root key in the GLB's translation, a zero
    // quaternion in the DeepMimic clip, a MAT-file's damaged endian indicator (called "big-endian").
    let run_f = "run --baseline --garment shorts --motion $F --out $O/out/a.pc2";
    let glb = std::fs::read(&inp.glb).unwrap();
    for (what, value, says) in [("NaN", f32::NAN, "not finite"), ("1e30", 1e30, "from the origin")] {
        let name = format!("poison-{what}.glb");
        let f = write(&inp.dir.join(&name), &poison_glb_translation(&glb, value));
        m.add(
            damaged,
            format!("run: GLB root key {what}"),
            run_f,
            &[("F", &f)],
            &[&name, "frame 4", says],
        );
    }
    let mut clip: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(motion("walk")).unwrap()).unwrap();
    for k in 4..8 {
        clip["Frames"][3][k] = 0.0.into(); // the root's rotation quaternion of frame 3
    }
    let f = write(&inp.dir.join("zero-quat.txt"), clip.to_string().as_bytes());
    m.add(
        damaged,
        "run: a zero root quaternion",
        run_f,
        &[("F", &f)],
        &["zero-quat.txt", "frame 3"],
    );
    let mut mat = inp.motions.iter().find(|(n, _)| *n == "info.mat").unwrap().1.clone();
    mat[126..128].copy_from_slice(b"XX");
    let f = write(&inp.dir.join("damaged/info.mat"), &mat);
    m.add(
        damaged,
        "run: a MAT-file's damaged header",
        run_f,
        &[("F", &f)],
        &["info.mat", "damaged header"],
    );

    // Class 6b: the other formats cut short: registered garment (OBJ, mask), body file, job file,
    // graph file, checkpoint parts.
    let obj = std::fs::read(garments.join("shorts.obj")).unwrap();
    let mask = std::fs::read(garments.join("shorts.garment.json")).unwrap();
    let dbody = std::fs::read(repo().join("samples/body/default.dbody")).unwrap();
    let graph = std::fs::read(repo().join("samples/graphs/drape.toml")).unwrap();
    let job = format!(
        "out = \"out\"\nformats = [\"pc2\"]\ngarments = [\"shorts\"]\nbaseline = true\n\n[[motions]]\npath = {:?}\nframes = \"0..3\"\n",
        motion("walk").display().to_string()
    );
    // A prefix of a text file can itself be valid (a job without its last line, a graph without its
    // last comment): the job is cut inside its values instead, the graph short of its tail.
    let inside = |token: &str, k: usize| job.find(token).unwrap() + k;
    let job_cuts = [
        0,
        inside("formats", 3),
        inside("\"pc2", 2),
        inside("baseline", 11),
        inside("path = ", 12),
        inside("\"0..3", 3),
    ];
    let run_g = "run --baseline --garment $G --motion $W --frames 0..3 --out $O/out/a.pc2";
    for (i, pct) in CUTS.into_iter().enumerate() {
        let g = write(&inp.dir.join(format!("obj{pct}/shorts.obj")), &cut(&obj, pct));
        write(&g.with_extension("garment.json"), &mask);
        m.add(
            damaged,
            format!("run: garment OBJ cut to {pct} %"),
            run_g,
            &[("G", &g)],
            &["shorts.obj"],
        );
        let g = write(&inp.dir.join(format!("mask{pct}/shorts.obj")), &obj);
        write(&g.with_extension("garment.json"), &cut(&mask, pct));
        m.add(
            damaged,
            format!("run: garment mask cut to {pct} %"),
            run_g,
            &[("G", &g)],
            &["shorts.garment.json"],
        );

        let b = write(&inp.dir.join(format!("body{pct}/b.dbody")), &cut(&dbody, pct));
        let v = [("B", b.as_path())];
        let what = format!("body file cut to {pct} %");
        let run_b = "run --baseline --garment shorts --body $B --motion $W --out $O/out/a.pc2";
        m.add(damaged, format!("run: {what}"), run_b, &v, &["b.dbody"]);
        m.add(
            damaged,
            format!("body pose: {what}"),
            "body pose --body $B --motion $W --out $O/out/a.pc2",
            &v,
            &["b.dbody"],
        );

        let f = write(&m.dir().join("job.toml"), &job.as_bytes()[..job_cuts[i]]);
        m.add(
            damaged,
            format!("batch: job file cut inside value {i}"),
            "batch $F",
            &[("F", &f)],
            &["job.toml"],
        );

        let f = write(&inp.dir.join(format!("graph{pct}/g.toml")), &cut(&graph, pct.min(90)));
        let what = format!("graph file cut to {pct} %");
        m.add(
            damaged,
            format!("graph check: {what}"),
            "graph check $F",
            &[("F", &f)],
            &["g.toml"],
        );
        let run_c = "run --garment shorts --config $F --motion $W --out $O/out/a.pc2";
        m.add(damaged, format!("run: {what}"), run_c, &[("F", &f)], &["g.toml"]);

        for part in ["config.json", "levels.0.bpk", "motion.json"] {
            let model = inp.dir.join(format!("model-{part}-{pct}"));
            copy_dir(&repo().join("samples/models/trained/body"), &model);
            let bytes = std::fs::read(model.join(part)).unwrap();
            write(&model.join(part), &cut(&bytes, pct));
            let run_m = "run --garment trousers --model $M --motion $W --out $O/out/a.pc2";
            m.add(
                damaged,
                format!("run: checkpoint {part} cut to {pct} %"),
                run_m,
                &[("M", &model)],
                &[part],
            );
        }
    }

    // Class 6c: missing inputs and folders where files belong, each naming the path and the reason.
    let missing = "6 missing inputs";
    let folder = inp.dir.join("a-folder.txt");
    std::fs::create_dir_all(&folder).unwrap();
    let run_f = "run --baseline --garment shorts --motion $F --out $O/out/a.pc2";
    let nothing = d.join("nothing");
    m.add(
        missing,
        "run --motion missing",
        run_f,
        &[("F", &nothing)],
        &[&nothing.display().to_string(), "No such file"],
    );
    m.add(
        missing,
        "run --motion a folder",
        run_f,
        &[("F", &folder)],
        &[&folder.display().to_string(), "folder"],
    );
    for (what, template) in [
        (
            "run --garment",
            "run --baseline --motion $W --garment nothing/x.obj --out $O/out/a.pc2",
        ),
        (
            "run --body",
            "run --baseline --motion $W --garment shorts --body nothing/b.dbody --out $O/out/a.pc2",
        ),
        (
            "run --model",
            "run --motion $W --garment shorts --model nothing/model --out $O/out/a.pc2",
        ),
        (
            "run --config",
            "run --motion $W --garment shorts --config nothing/g.toml --out $O/out/a.pc2",
        ),
        ("batch", "batch nothing/job.toml"),
        ("graph check", "graph check nothing/g.toml"),
        (
            "dataset build --sim",
            "dataset build --sim nothing/sim --out $O/out/data",
        ),
        ("eval --data", "eval --baseline --data nothing/data"),
    ] {
        m.add(missing, what, template, &[], &["nothing/"]);
    }

    // Class 3: hostile names, and outputs that would replace inputs or each other.
    let paths = "3 paths";
    for (what, name) in [
        ("parent", "../../escape"),
        ("absolute", "/tmp/escape"),
        ("sub-folder", "a/b"),
        ("control character", "a\u{7}b"),
    ] {
        // TOML's escapes, not Rust's.
        let quoted = name.replace('\u{7}', "\\u0007");
        let f = write(
            &m.dir().join("job.toml"),
            format!("{job}name = \"{quoted}\"\n").as_bytes(),
        );
        m.add(
            paths,
            format!("batch: item named by a {what}"),
            "batch $F",
            &[("F", &f)],
            &["job.toml", "cannot name a file"],
        );
        // (No name here has whitespace: each stays one word of the template.)
        let reg = format!("garment register --obj $G --out $O/out --name {name}");
        let v = [("G", garments.join("shorts.obj"))];
        let v: Vec<(&str, &Path)> = v.iter().map(|(n, p)| (*n, p.as_path())).collect();
        m.add(
            paths,
            format!("garment register --name: a {what}"),
            &reg,
            &v,
            &["garment name", "cannot name a file"],
        );
    }
    // Each case its own copy of the motion, so one that overwrites it does not fail the next.
    for (what, template) in [
        ("run", "run --baseline --garment shorts --motion $F --out $F"),
        ("body pose", "body pose --motion $F --out $O/in/./walk.glb"),
        ("simulate", "simulate --garment shorts --motion $F --out $F"),
    ] {
        let f = write(&m.dir().join("in/walk.glb"), &glb);
        m.add(
            paths,
            format!("{what}: --out is the --motion"),
            template,
            &[("F", &f)],
            &["would overwrite the input"],
        );
        m.keeping(&[&f]);
    }
    let g = write(&m.dir().join("g/shorts.obj"), &obj);
    let gm = write(&g.with_extension("garment.json"), &mask);
    let run_g = "run --baseline --garment $G --motion $W --out $O/g.obj";
    m.add(
        paths,
        "run: an OBJ sequence over the garment's folder",
        run_g,
        &[("G", &g)],
        &["would overwrite the input"],
    );
    m.keeping(&[&g, &gm]);
    let notes = write(&m.dir().join("shot/notes.txt"), b"mine");
    let run_shot = "run --baseline --garment shorts --motion $W --out $O/shot.obj";
    m.add(
        paths,
        "run: an OBJ sequence over a folder of the user's files",
        run_shot,
        &[],
        &["notes.txt", "replaces its folder whole"],
    );
    m.keeping(&[&notes]);
    for (what, outs, says) in [
        (
            "one output twice",
            "--out $O/out/a.pc2 --out $O/out/a.pc2",
            "given twice",
        ),
        (
            "a PC2 and its own body cache",
            "--with-body --out $O/out/a.pc2 --out $O/out/a.body.pc2",
            "both write",
        ),
        (
            "one output by two spellings",
            "--out $O/out/a.usdc --out $O/out/./a.usdc",
            "given twice",
        ),
    ] {
        let t = format!("run --baseline --garment shorts --motion $W {outs}");
        m.add(paths, format!("run: {what}"), &t, &[], &[says]);
    }

    // Class 4: settings out of range, from flags and from job files alike.
    let bounds = "4 bounds";
    let many = vec!["0"; 41].join(",");
    for (what, extra, says) in [
        ("push-out of a kilometre", "--push-out-mm 1000000", "--push-out-mm"),
        ("negative push-out", "--push-out-mm=-1", "--push-out-mm"),
        ("NaN push-out", "--push-out-mm NaN", "--push-out-mm"),
        ("no samples", "--samples 0", "--samples"),
        ("a million samples", "--samples 1000000", "--samples"),
        ("no levels", "--levels 0", "--levels"),
        ("no preview frames", "--preview-frames 0", "--preview-frames"),
        ("65 preview frames", "--preview-frames 65", "--preview-frames"),
        ("no clip frames", "--clip-frames 0", "--clip-frames"),
        ("betas far out", "--betas 50", "--betas"),
        ("NaN betas", "--betas NaN", "--betas"),
        ("more betas than the body has", &format!("--betas {many}"), "--betas"),
        ("frames backwards", "--frames 9..3", "frames 9..3"),
        ("frames past the end", "--frames 500..600", "frames 500..600"),
        ("frames not numbers", "--frames a..b", "frames"),
        ("an unknown device", "--device tpu", "tpu"),
    ] {
        let t = format!("run --baseline --garment shorts --motion $W --out $O/out/a.usdc {extra}");
        m.add(bounds, format!("run: {what}"), &t, &[], &[says]);
    }
    let run_l = "run --garment trousers --levels 3 --motion $W --out $O/out/a.pc2";
    m.add(
        bounds,
        "run: more levels than the model has",
        run_l,
        &[],
        &["levels: 3", "has 1"],
    );
    for (what, setting, says) in [
        ("push-out of a kilometre", "push_out_mm = 1e6", "push_out_mm"),
        ("no levels", "levels = 0", "levels"),
        ("no samples", "samples = 0", "samples"),
        ("betas far out", "betas = [50.0]", "betas"),
        ("no clip frames", "clip_frames = 0", "clip_frames"),
        ("an unknown key", "frobnicate = 3", "frobnicate"),
    ] {
        let text = job.replacen("baseline = true", &format!("baseline = true\n{setting}"), 1);
        let f = write(&m.dir().join("job.toml"), text.as_bytes());
        m.add(
            bounds,
            format!("batch: {what}"),
            "batch $F",
            &[("F", &f)],
            &["job.toml", says],
        );
    }
    for (what, template, says) in [
        (
            "simulate: an unknown fabric",
            "simulate --garment shorts --fabric wool --motion $W --out $O/out/a.pc2",
            "wool",
        ),
        (
            "simulate: frames backwards",
            "simulate --garment shorts --frames 5..2 --motion $W --out $O/out/a.pc2",
            "5..2",
        ),
        (
            "preview: no frames",
            "preview --count 0 --motion $W --out $O/out/a.png",
            "--count",
        ),
        (
            "body pose: NaN betas",
            "body pose --betas 1,NaN --motion $W --out $O/out/a.pc2",
            "--betas",
        ),
        (
            "body pose: frames past the end",
            "body pose --frames 100..200 --motion $W --out $O/out/a.pc2",
            "100..200",
        ),
        (
            "dataset simulate: no jobs",
            "dataset simulate --garments shorts --jobs 0 --motions $W --out $O/out/sim",
            "--jobs",
        ),
    ] {
        m.add(bounds, what, template, &[], &[says]);
    }
    check(m, "Hostile inputs: damaged files, paths, bounds, missing inputs");
}

/// The GLB with its first translation channel's key 4 set to `value` (x).
fn poison_glb_translation(glb: &[u8], value: f32) -> Vec<u8> {
    let json_len = u32::from_le_bytes(glb[12..16].try_into().unwrap()) as usize;
    let json: serde_json::Value = serde_json::from_slice(&glb[20..20 + json_len]).unwrap();
    let bin = 20 + json_len + 8;
    let anim = &json["animations"][0];
    let channel = anim["channels"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["target"]["path"] == "translation")
        .unwrap();
    let sampler = &anim["samplers"][channel["sampler"].as_u64().unwrap() as usize];
    let acc = &json["accessors"][sampler["output"].as_u64().unwrap() as usize];
    let view = &json["bufferViews"][acc["bufferView"].as_u64().unwrap() as usize];
    let at = bin
        + view["byteOffset"].as_u64().unwrap_or(0) as usize
        + acc["byteOffset"].as_u64().unwrap_or(0) as usize
        + 4 * 12;
    let mut out = glb.to_vec();
    out[at..at + 4].copy_from_slice(&value.to_le_bytes());
    out
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap().flatten() {
        std::fs::copy(e.path(), to.join(e.file_name())).unwrap();
    }
}

/// Temporaries, partial folders and locks among `left` (what no complete output is).
fn unfinished(left: &[String]) -> Vec<&String> {
    left.iter()
        .filter(|p| {
            let name = p.rsplit('/').next().unwrap_or(p);
            name.ends_with(".tmp") || name.contains(".partial") || name.ends_with(".lock")
        })
        .collect()
}

/// How a mount namespace with a tmpfs can be had here: `unshare -rm` (no root needed), or plain
/// `unshare -m` as root; `None` where neither can.
fn namespace_runner() -> Option<Vec<&'static str>> {
    for runner in [vec!["unshare", "-rm"], vec!["unshare", "-m"]] {
        let probe = Command::new(runner[0])
            .args(&runner[1..])
            .args(["sh", "-c", "mount -t tmpfs -o size=16k tmpfs /tmp && echo ok"])
            .output();
        if probe.is_ok_and(|o| String::from_utf8_lossy(&o.stdout).contains("ok")) {
            return Some(runner);
        }
    }
    None
}

/// Class 2: every command that writes, on a disk that fills up (a tmpfs of a few kB to a few hundred,
/// so some fail on their first write and some mid-file): an error naming the file with the OS reason,
/// status 1, and nothing left but complete files.
#[test]
fn a_full_disk_fails_every_writer_cleanly() {
    let Some(runner) = namespace_runner() else {
        // A test that quietly passes is not one: say so loudly (CI's machine has user namespaces).
        eprintln!("SKIPPED: no mount namespace (unshare -rm / -m) on this machine: the full-disk class is untested");
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let walk = motion("walk");
    let job = d.join("job.toml");
    std::fs::write(
        &job,
        format!(
            "out = \"disk/out\"\nformats = [\"usdc\", \"pc2\"]\ngarments = [\"shorts\"]\nbaseline = true\n\n[[motions]]\npath = {:?}\n",
            walk.display().to_string()
        ),
    )
    .unwrap();
    let motions = d.join("motions");
    std::fs::create_dir_all(&motions).unwrap();
    std::fs::copy(&walk, motions.join("humanoid3d_walk.txt")).unwrap();
    let disk = "DISK";
    // (name, tmpfs size, args with DISK for the tmpfs, files allowed to stay when complete)
    let mut cases: Vec<(String, &str, Vec<String>, Vec<&str>)> = Vec::new();
    let run = |out: &str| -> Vec<String> {
        [
            "--quiet",
            "run",
            "--baseline",
            "--garment",
            "shorts",
            "--with-body",
            "--motion",
        ]
        .iter()
        .map(|s| s.to_string())
        .chain([walk.display().to_string(), "--out".into(), format!("{disk}/{out}")])
        .collect()
    };
    for size in ["16k", "256k"] {
        // (A preview sheet fits in 256 kB: it is on the first row only.)
        for out in ["a.usdc", "a.usda", "a.glb", "a.pc2", "a.obj", "a.png"]
            .into_iter()
            .filter(|o| size == "16k" || *o != "a.png")
        {
            cases.push((format!("run --out {out}"), size, run(out), vec![]));
        }
        let s = |v: &[&str]| {
            v.iter()
                .map(|x| x.replace("WALK", &walk.display().to_string()))
                .collect::<Vec<_>>()
        };
        cases.push((
            "simulate with a preview".into(),
            size,
            // 24 frames of the shorts' 1,000 vertices: 290 kB of PC2.
            s(&[
                "--quiet",
                "simulate",
                "--garment",
                "shorts",
                "--frames",
                "0..24",
                "--motion",
                "WALK",
                "--out",
                "DISK/s.pc2",
                "--preview",
                "DISK/s.png",
            ]),
            // The cache may be complete when the sheet is what does not fit.
            vec!["s.pc2"],
        ));
        cases.push((
            "body pose".into(),
            size,
            s(&["--quiet", "body", "pose", "--motion", "WALK", "--out", "DISK/b.usdc"]),
            vec![],
        ));
        cases.push((
            "preview".into(),
            size,
            s(&[
                "--quiet",
                "preview",
                "--count",
                "16",
                "--motion",
                "WALK",
                "--out",
                "DISK/p.png",
            ]),
            vec![],
        ));
        // Garments that fit stay, each whole (its OBJ with its mask); the picture may be missing.
        cases.push((
            "garment make all".into(),
            size,
            s(&["--quiet", "garment", "make", "all", "--out", "DISK/g"]),
            vec!["g", "g/*.obj+g/*.garment.json", "g/*.template.png"],
        ));
        cases.push((
            "uv encode".into(),
            size,
            s(&[
                "--quiet",
                "uv",
                "encode",
                "--garment",
                "shorts",
                "--motion",
                "WALK",
                "--out",
                "DISK/uv",
            ]),
            vec!["uv", "uv/*.exr", "uv/*.png"],
        ));
        cases.push((
            "batch".into(),
            size,
            vec!["--quiet".into(), "batch".into(), job.display().to_string()],
            vec!["out"],
        ));
        cases.push((
            "dataset simulate".into(),
            size,
            vec![
                "--quiet".into(),
                "dataset".into(),
                "simulate".into(),
                "--garments".into(),
                "shorts".into(),
                "--motions".into(),
                motions.display().to_string(),
                "--out".into(),
                format!("{disk}/sim"),
            ],
            // The index lists the failed item (a rerun resumes from it).
            vec!["sim", "sim/garments", "sim/items", "sim/garments/*", "sim/index.json"],
        ));
    }
    // The batch's job names its out folder under the tmpfs: DISK is the folder `disk` beside it.
    let mut tally = Tally::default();
    for (i, (name, size, args, allowed)) in cases.iter().enumerate() {
        let mount = if name == "batch" {
            d.join("disk")
        } else {
            d.join(format!("disk{i}"))
        };
        std::fs::create_dir_all(&mount).unwrap();
        let args: Vec<String> = args
            .iter()
            .map(|a| a.replace(disk, &mount.display().to_string()))
            .collect();
        let script = "mount -t tmpfs -o size=$1 tmpfs \"$2\" || exit 99; d=\"$2\"; shift 2; \"$@\"; rc=$?; \
                      echo '--- left'; (cd \"$d\" && find . -mindepth 1 | sed 's|^\\./||'); exit $rc";
        let mut cmd = Command::new(runner[0]);
        cmd.args(&runner[1..])
            .args(["sh", "-c", script, "sh", size])
            .arg(&mount)
            .arg(env!("CARGO_BIN_EXE_drape"))
            .args(&args)
            .current_dir(repo());
        let (code, stdout, stderr) = run_limited(&mut cmd, Duration::from_secs(120));
        let left: Vec<String> = stdout
            .split_once("--- left\n")
            .map(|(_, l)| l.lines().map(String::from).collect())
            .unwrap_or_default();
        let stray: Vec<&String> = left
            .iter()
            .filter(|p| !allowed.iter().any(|a| matches(a, p, &left)))
            .collect();
        let verdict = if code == Some(99) {
            Err("the tmpfs could not be mounted".to_string())
        } else if stderr.contains("panicked") {
            Err(format!("panicked: {stderr}"))
        } else if code != Some(1) {
            Err(format!("exit {code:?}, expected 1: {stderr}"))
        } else if !stderr.contains("No space left on device") || !stderr.contains(&mount.display().to_string()) {
            Err(format!("the message lacks the reason or the path: {stderr}"))
        } else if !unfinished(&left).is_empty() || !stray.is_empty() {
            Err(format!("left behind: {left:?}"))
        } else {
            Ok(())
        };
        let class = if *size == "16k" {
            "2 full disk (16 kB)"
        } else {
            "2 full disk (256 kB)"
        };
        tally.record(class, &format!("{name} on {size}"), verdict);
    }
    tally.finish("Full disk");
}

/// Whether `path` is allowed by `pattern`: a literal, `DIR/*.EXT` (any file of that extension in
/// DIR), or `A+B` (an A whose same-stem B is there too: a garment's OBJ only with its mask).
fn matches(pattern: &str, path: &str, all: &[String]) -> bool {
    if let Some((a, b)) = pattern.split_once('+') {
        let (Some(sa), Some(sb)) = (a.split_once('*'), b.split_once('*')) else {
            return false;
        };
        let stem =
            |p: &str, (pre, suf): (&str, &str)| p.strip_prefix(pre).and_then(|r| r.strip_suffix(suf)).map(String::from);
        return match (stem(path, sa), stem(path, sb)) {
            (Some(s), _) => all.contains(&format!("{}{s}{}", sb.0, sb.1)),
            (_, Some(s)) => all.contains(&format!("{}{s}{}", sa.0, sa.1)),
            _ => false,
        };
    }
    match pattern.split_once('*') {
        Some((pre, suf)) => path.starts_with(pre) && path.ends_with(suf) && !path[pre.len()..].contains('/'),
        None => path == pattern,
    }
}

/// Class 1: SIGINT and SIGTERM at seeded random moments (50 ms to 2 s in) into every long-running
/// command: status 130 saying "cancelled" (or 0 where the command was done first), and nothing left
/// but complete files: no temporaries, partial folders or locks, and after a cancel none of the
/// outputs.
#[test]
fn signals_at_random_moments_cancel_cleanly() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    // The spin thirty times over (3,210 frames): seconds of work for every command on any machine.
    let spin: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(motion("spin")).unwrap()).unwrap();
    let frames: Vec<serde_json::Value> = (0..30)
        .flat_map(|_| spin["Frames"].as_array().unwrap().clone())
        .collect();
    let motions = d.join("motions");
    let long = write(
        &motions.join("long.txt"),
        serde_json::json!({"Loop": "none", "Frames": frames})
            .to_string()
            .as_bytes(),
    );
    let l = long.display().to_string();
    let commands: Vec<(&str, Vec<String>, Vec<&str>)> = vec![
        (
            "run",
            [
                "run",
                "--baseline",
                "--garment",
                "shorts",
                "--with-body",
                "--motion",
                &l,
                "--out",
                "OUT/a.usdc",
                "--out",
                "OUT/a.glb",
                "--out",
                "OUT/a.pc2",
                "--out",
                "OUT/a.obj",
                "--out",
                "OUT/a.png",
            ]
            .map(String::from)
            .to_vec(),
            vec![],
        ),
        (
            "simulate",
            [
                "simulate",
                "--garment",
                "shorts",
                "--motion",
                &l,
                "--out",
                "OUT/s.usdc",
                "--preview",
                "OUT/s.png",
            ]
            .map(String::from)
            .to_vec(),
            vec![],
        ),
        (
            "body pose",
            ["body", "pose", "--motion", &l, "--out", "OUT/b.usdc"]
                .map(String::from)
                .to_vec(),
            vec![],
        ),
        (
            "preview",
            ["preview", "--count", "3000", "--motion", &l, "--out", "OUT/p.png"]
                .map(String::from)
                .to_vec(),
            vec![],
        ),
        (
            "batch",
            ["batch", "OUT/job.toml"].map(String::from).to_vec(),
            vec!["job.toml", "out"],
        ),
        (
            "dataset simulate",
            [
                "dataset",
                "simulate",
                "--garments",
                "shorts",
                "--motions",
                &motions.display().to_string(),
                "--out",
                "OUT/sim",
            ]
            .map(String::from)
            .to_vec(),
            vec!["sim", "sim/garments", "sim/garments/*", "sim/items", "sim/index.json"],
        ),
    ];
    let mut seed: u64 = 0x5EED_0017;
    let mut next = || {
        seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        50 + (seed >> 33) % 1950
    };
    let mut tally = Tally::default();
    let mut n = 0;
    for (name, args, allowed) in &commands {
        for signal in ["INT", "TERM"] {
            for _ in 0..2 {
                let delay = Duration::from_millis(next());
                let out = d.join(format!("case{n}"));
                n += 1;
                std::fs::create_dir_all(&out).unwrap();
                if *name == "batch" {
                    let job = format!(
                        "out = \"out\"\nformats = [\"usdc\", \"pc2\"]\ngarments = [\"shorts\"]\nbaseline = true\nwith_body = true\n\n[[motions]]\npath = {l:?}\n"
                    );
                    std::fs::write(out.join("job.toml"), job).unwrap();
                }
                let args: Vec<String> = args
                    .iter()
                    .map(|a| a.replace("OUT", &out.display().to_string()))
                    .collect();
                let mut child = drape()
                    .arg("--quiet")
                    .args(&args)
                    .stdout(Stdio::null())
                    .stderr(Stdio::piped())
                    .spawn()
                    .unwrap();
                std::thread::sleep(delay);
                let finished_first = child.try_wait().unwrap().is_some();
                if !finished_first {
                    Command::new("kill")
                        .args([format!("-{signal}"), child.id().to_string()])
                        .status()
                        .unwrap();
                }
                let t0 = Instant::now();
                let status = loop {
                    if let Some(s) = child.try_wait().unwrap() {
                        break Some(s);
                    }
                    if t0.elapsed() > Duration::from_secs(15) {
                        child.kill().ok();
                        break None;
                    }
                    std::thread::sleep(Duration::from_millis(10));
                };
                let mut stderr = String::new();
                child.stderr.take().unwrap().read_to_string(&mut stderr).ok();
                let left = listing(&out);
                let stray: Vec<&String> = left
                    .iter()
                    .filter(|p| !allowed.iter().any(|a| matches(a, p, &left)))
                    .collect();
                let verdict = match status.and_then(|s| s.code()) {
                    None => Err(format!("still running 15 s after SIG{signal}")),
                    _ if stderr.contains("panicked") => Err(format!("panicked: {stderr}")),
                    Some(130) if !stderr.contains("cancelled") => {
                        Err(format!("status 130 but no word of the cancel: {stderr}"))
                    }
                    Some(130) if !unfinished(&left).is_empty() || !stray.is_empty() => {
                        Err(format!("left behind: {left:?}"))
                    }
                    Some(130) => Ok(()),
                    Some(0) if finished_first && unfinished(&left).is_empty() => Ok(()),
                    Some(c) => Err(format!("exit {c} after SIG{signal} at {delay:?}: {stderr}")),
                };
                tally.record(&format!("1 SIG{signal}"), &format!("{name} at {delay:?}"), verdict);
            }
        }
    }
    tally.finish("Signals");
}

/// Class 1 for training: SIGINT or SIGTERM at seeded random moments into `drape train` on tiny data:
/// status 130, the checkpoint saved (nothing is lost), no temporaries, and `--resume` goes on from it
/// to the end.
#[test]
fn training_stopped_by_a_signal_keeps_its_checkpoint_and_resumes() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let motions = d.join("motions");
    for (clip, frames) in [("walk", 6), ("run", 5)] {
        let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(motion(clip)).unwrap()).unwrap();
        let short = serde_json::json!({"Loop": "none", "Frames": v["Frames"].as_array().unwrap()[..frames]});
        write(
            &motions.join(format!("{clip}{frames}.txt")),
            short.to_string().as_bytes(),
        );
    }
    let vars = [("M", motions.as_path()), ("D", d)];
    ok(drape().args(line(
        "--quiet dataset simulate --garments shorts --motions $M --out $D/sim",
        &vars,
    )));
    ok(drape().args(line(
        "--quiet dataset build --val run5 --sim $D/sim --out $D/data",
        &vars,
    )));
    // Long enough that the last signal (2.8 s) still finds it running: 20 steps ended before it once
    // the step got faster (session 24's training LayerNorm node, measured with the step on rayon's
    // pool, an experiment not kept).
    const STEPS: usize = 100;
    let train = format!(
        "--quiet train --config small --levels 1 --batch 2 --steps {STEPS} --val-frames 2 --data $D/data --out $D/run"
    );
    let train = train.as_str();
    let mut tally = Tally::default();
    for (i, (signal, delay_ms)) in [("INT", 1200), ("TERM", 2000), ("INT", 2800)].into_iter().enumerate() {
        let vars = [("D", d.join(format!("case{i}")))];
        let vars: Vec<(&str, &Path)> = vec![("D", vars[0].1.as_path())];
        std::fs::create_dir_all(vars[0].1).unwrap();
        std::os::unix::fs::symlink(d.join("data"), vars[0].1.join("data")).unwrap();
        let mut child = drape()
            .args(line(train, &vars))
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        std::thread::sleep(Duration::from_millis(delay_ms));
        let verdict = if child.try_wait().unwrap().is_some() {
            Err(format!(
                "training ended before SIG{signal} at {delay_ms} ms: make the run longer"
            ))
        } else {
            Command::new("kill")
                .args([format!("-{signal}"), child.id().to_string()])
                .status()
                .unwrap();
            let status = child.wait().unwrap();
            let mut stderr = String::new();
            child.stderr.take().unwrap().read_to_string(&mut stderr).ok();
            let run = vars[0].1.join("run");
            let left = listing(&run);
            if status.code() != Some(130) || !stderr.contains("cancelled") {
                Err(format!("{status:?}: {stderr}"))
            } else if !unfinished(&left).is_empty() {
                Err(format!("left behind: {left:?}"))
            } else if !run.join("checkpoint/trainer.json").is_file() {
                Err(format!("no checkpoint saved: {left:?}"))
            } else {
                let resumed = drape()
                    .args(line(&format!("{train} --resume"), &vars))
                    .output()
                    .unwrap();
                let steps = std::fs::read_to_string(run.join("log.jsonl"))
                    .unwrap_or_default()
                    .lines()
                    .filter(|l| l.contains("\"kind\":\"step\""))
                    .count();
                if !resumed.status.success() {
                    Err(format!(
                        "the resume failed: {}",
                        String::from_utf8_lossy(&resumed.stderr)
                    ))
                } else if steps != STEPS {
                    Err(format!("{steps} steps logged after the resume, expected {STEPS}"))
                } else {
                    Ok(())
                }
            }
        };
        tally.record(
            &format!("1 SIG{signal} into train"),
            &format!("at {delay_ms} ms"),
            verdict,
        );
    }
    tally.finish("Training and signals");
}
