//! One validation for the flags and the job file (issue 17 class 4, on issue 16's run config): every
//! setting out of its bounds is refused by `drape run` under the flag's name and by `drape batch`
//! under the job file's key, with exit status 1, before any work and with nothing written. (A job
//! file once took `levels = 0` and a negative push-out that the flags refused, and both took a
//! push-out of a kilometre.)

mod common;

use common::{drape, motion, tree};

/// (flag arguments, job-file line, the flag's name, the key, a word of the reason).
const CASES: [(&[&str], &str, &str, &str, &str); 12] = [
    (&["--levels", "0"], "levels = 0", "--levels", "levels", "at least 1"),
    (
        &["--push-out-mm=-3"],
        "push_out_mm = -3.0",
        "--push-out-mm",
        "push_out_mm",
        "[0, 20]",
    ),
    (
        &["--push-out-mm", "1e6"],
        "push_out_mm = 1e6",
        "--push-out-mm",
        "push_out_mm",
        "[0, 20]",
    ),
    (
        &["--push-out-mm", "NaN"],
        "push_out_mm = nan",
        "--push-out-mm",
        "push_out_mm",
        "not a distance",
    ),
    (
        &["--preview-frames", "0"],
        "preview_frames = 0",
        "--preview-frames",
        "preview_frames",
        "1..=64",
    ),
    (
        &["--preview-frames", "1000000"],
        "preview_frames = 1000000",
        "--preview-frames",
        "preview_frames",
        "1..=64",
    ),
    (
        &["--clip-frames", "0"],
        "clip_frames = 0",
        "--clip-frames",
        "clip_frames",
        "at least 1",
    ),
    (&["--samples", "0"], "samples = 0", "--samples", "samples", "at least 1"),
    (
        &["--samples", "2"],
        "samples = 2",
        "--samples",
        "samples",
        "deterministic",
    ),
    (
        &["--betas", "nan"],
        "betas = [nan]",
        "--betas",
        "betas",
        "not a finite number",
    ),
    (&["--betas", "50"], "betas = [50.0]", "--betas", "betas", "50"),
    (&["--device", "tpu"], "device = \"tpu\"", "--device", "device", "tpu"),
];

#[test]
fn every_bound_is_the_same_for_flags_and_job_files() {
    let dir = tempfile::tempdir().unwrap();
    let walk = motion("walk");
    for (args, line, flag, key, why) in CASES {
        // drape run, baseline (the settings are checked before the mode matters).
        let out_dir = dir.path().join(format!("run-{key}"));
        let run = drape()
            .args(["run", "--baseline", "--garment", "shorts", "--frames", "0..3"])
            .args(args)
            .arg("--motion")
            .arg(&walk)
            .arg("--out")
            .arg(out_dir.join("a.pc2"))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&run.stderr);
        assert_eq!(run.status.code(), Some(1), "{args:?}: {err}");
        assert!(
            err.contains(&format!("{flag}:")) && err.contains(why),
            "{args:?}: {err}"
        );
        assert!(tree(&out_dir).is_empty(), "{args:?} wrote {:?}", tree(&out_dir));
        // drape batch with the same setting in its job file.
        let job_dir = dir.path().join(format!("job-{key}-{}", line.len()));
        std::fs::create_dir_all(&job_dir).unwrap();
        let job = job_dir.join("job.toml");
        std::fs::write(
            &job,
            format!(
                "out = \"out\"\nformats = [\"pc2\"]\ngarments = [\"shorts\"]\nbaseline = true\n{line}\n\n\
                 [[motions]]\npath = {walk:?}\nframes = \"0..3\"\n"
            ),
        )
        .unwrap();
        let batch = drape().args(["batch", "--quiet"]).arg(&job).output().unwrap();
        let err = String::from_utf8_lossy(&batch.stderr);
        assert_eq!(batch.status.code(), Some(1), "{line}: {err}");
        assert!(
            err.contains("job.toml") && err.contains(&format!("{key}:")) && err.contains(why),
            "{line}: {err}"
        );
        assert_eq!(
            tree(&job_dir),
            [std::path::PathBuf::from("job.toml")],
            "{line} wrote files"
        );
    }
}
