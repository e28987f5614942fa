//! The project's .npz writer (used to make the AMASS and SMPL test fixtures) against numpy, the
//! reference every real .npz comes from: numpy reads what it writes with the same names, dtypes,
//! shapes and values; and the project's reader reads what numpy writes (compressed and not).

mod common;

use std::io::Cursor;
use std::process::Command;

use common::{ok, python};
use drape_stages::formats::npz::{NpzArchive, NpzWriter};

#[test]
fn numpy_reads_the_npz_writer_and_the_reader_reads_numpy() {
    let dir = tempfile::tempdir().unwrap();
    let ours = dir.path().join("ours.npz");
    let f32s: Vec<f32> = (0..6).map(|i| i as f32 * 0.25 - 0.5).collect();
    let f64s = [1e-300, -2.5, std::f64::consts::PI, 1e300];
    let mut w = NpzWriter::new(Cursor::new(Vec::new()));
    w.array("poses", &[2, 3], &f32s).unwrap();
    w.array("trans", &[4], &f64s).unwrap();
    w.array("rate", &[], &[120.0f64]).unwrap();
    w.strings("gender", &[], &["female"]).unwrap();
    std::fs::write(&ours, w.finish().unwrap().into_inner()).unwrap();
    let script = format!(
        "import json, numpy as np\n\
         z = np.load(r'{}')\n\
         print(json.dumps({{k: [str(z[k].dtype), list(z[k].shape), z[k].tolist()] for k in sorted(z.files)}}))\n",
        ours.display()
    );
    let out = ok(Command::new(python()).args(["-c", &script]));
    let got: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let want = serde_json::json!({
        "gender": ["<U6", [], "female"],
        "poses": ["float32", [2, 3], [[-0.5, -0.25, 0.0], [0.25, 0.5, 0.75]]],
        "rate": ["float64", [], 120.0],
        "trans": ["float64", [4], f64s],
    });
    assert_eq!(got, want);

    // numpy's own archives, stored and deflated, read back by the project's reader.
    for (name, save) in [("plain.npz", "savez"), ("deflated.npz", "savez_compressed")] {
        let p = dir.path().join(name);
        ok(Command::new(python()).args([
            "-c",
            &format!(
                "import numpy as np\nnp.{save}(r'{}', a=np.arange(12, dtype=np.float32).reshape(3, 4) / 8, b=np.array([-1.5, 2e-310]))",
                p.display()
            ),
        ]));
        let mut z = NpzArchive::new(std::fs::File::open(&p).unwrap()).unwrap();
        let mut names: Vec<&str> = z.array_names().collect();
        names.sort();
        assert_eq!(names, ["a", "b"], "{name}");
        let a = z.by_name("a").unwrap().unwrap();
        assert_eq!(a.shape(), &[3, 4]);
        let a: Vec<f32> = a.into_vec().unwrap();
        assert_eq!(a, (0..12).map(|i| i as f32 / 8.0).collect::<Vec<_>>(), "{name}");
        let b: Vec<f64> = z.by_name("b").unwrap().unwrap().into_vec().unwrap();
        assert_eq!(b, [-1.5, 2e-310], "{name}");
    }
}
