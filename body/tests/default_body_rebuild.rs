//! The shipped default body (`samples/body/default.dbody`, embedded in the binary) is exactly what
//! the MakeHuman builder makes from the CC0 assets it came from (`../shared/assets/makehuman`, the
//! same command as samples/body/README.md): rebuilt and compared byte for byte. The builder's own
//! figures (joint means, slider targets, the regressor, the PCA) had no test that could see a
//! wrong one; this one sees any (cargo-mutants, session 24: `mean`'s `/` → `%`, a slider weight's
//! `*` → `+`).

use std::path::Path;

use drape_body::makehuman::{BuildOptions, build};

#[test]
fn the_default_body_rebuilds_bit_for_bit_from_its_assets() {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let assets = repo.join("../shared/assets/makehuman");
    assert!(
        assets.join("base.obj").is_file(),
        "{}: the MakeHuman assets the default body is built from (../shared, beside the checkout)",
        assets.display()
    );
    let (model, prov, report) = build(&assets, &BuildOptions::default()).expect("the build");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("default.dbody");
    drape_body::file::write(&out, &model, &prov).unwrap();
    let (got, want) = (
        std::fs::read(&out).unwrap(),
        std::fs::read(repo.join("samples/body/default.dbody")).unwrap(),
    );
    assert_eq!(got.len(), want.len(), "file size ({} vertices)", report.vertices);
    let first = got.iter().zip(&want).position(|(a, b)| a != b);
    assert!(
        first.is_none(),
        "the rebuilt body differs from the shipped one at byte {first:?}"
    );
}
