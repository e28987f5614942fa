//! Build the default body without the CLI (same as `drape body build`):
//! `cargo run --release -p drape-body --example build_default -- ../shared/assets/makehuman samples/body`

use std::path::Path;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let (from, out) = match args.as_slice() {
        [_, f, o] => (Path::new(f), Path::new(o)),
        _ => return Err("usage: build_default MAKEHUMAN_DIR OUT_DIR".into()),
    };
    let t0 = std::time::Instant::now();
    let (model, prov, rep) = drape_body::makehuman::build(from, &Default::default())?;
    std::fs::create_dir_all(out)?;
    drape_body::file::write(&out.join("default.dbody"), &model, &prov)?;
    std::fs::copy(from.join("LICENSE-CC0.md"), out.join("LICENSE-CC0.md"))?;
    println!("{rep:#?}\nbuilt in {:.1} s", t0.elapsed().as_secs_f32());
    Ok(())
}
