//! Regenerates the committed atlases and their pictures (ignored in normal runs):
//! `cargo test -p drape-body --release --test uv_atlas_samples -- --ignored --nocapture` writes
//! samples/atlas/{body,skirt}.uvatlas, `NAME.png` (rest position as colour, mesh edges drawn, 1024 × 512)
//! and `NAME.anisotropy.png` (σ₁/σ₂ per face: 1 blue, 2 green, 4 yellow, ≥ 8 red), and prints the
//! metrics.

mod garment_common;

use std::path::Path;

use drape_body::garment::Topology;
use drape_body::garment::skirt::skirt_topology;
use drape_body::uv::UvAtlas;
use drape_body::uv::preview::{PreviewKind, preview};
use drape_formats::image::{FloatImage, write_png};

#[test]
#[ignore]
fn regenerate_atlases() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .join("samples/atlas");
    let m = garment_common::body();
    std::fs::create_dir_all(&root).unwrap();
    for topo in [Topology::body(&m), skirt_topology(&m).unwrap()] {
        let a = UvAtlas::build(&m, &topo).unwrap();
        let name = topo.kind.name();
        std::fs::write(root.join(format!("{name}.uvatlas")), a.to_bytes()).unwrap();
        println!("{name}: {:?}", a.metrics(&topo.rest, &topo.faces));
        for (kind, suffix) in [(PreviewKind::Position, ""), (PreviewKind::Anisotropy, ".anisotropy")] {
            let img = preview(&a, &topo.rest, &topo.faces, 2, kind);
            let fi = FloatImage {
                height: img.height,
                width: img.width,
                channels: 3,
                data: img.data.clone(),
            };
            let path = root.join(format!("{name}{suffix}.png"));
            write_png(&path, &fi, [0.0; 3], [1.0; 3], Some(&img.mask), [255, 255, 255]).unwrap();
        }
    }
}
