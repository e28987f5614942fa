//! Regenerates the committed samples (ignored in normal runs):
//! `cargo test -p drape-body --release --test garment_samples -- --ignored` writes the six built-in
//! garments to samples/garments/, both atlases to samples/atlas/, and a PNG of each garment's template
//! UV image beside it (the same as `drape garment make all` and `drape uv atlas`).

mod garment_common;

use std::path::Path;

use drape_body::garment::skirt::skirt_topology;
use drape_body::garment::template::{self, GarmentParams, KINDS};
use drape_body::garment::{Topology, TopologyKind, file};
use drape_body::uv::{RasterPlan, UvAtlas, texture};
use drape_formats::image::{FloatImage, write_png};

#[test]
#[ignore]
fn regenerate_samples() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap();
    let m = garment_common::body();
    let (b, s) = (Topology::body(&m), skirt_topology(&m).unwrap());
    let (ab, as_) = (UvAtlas::build(&m, &b).unwrap(), UvAtlas::build(&m, &s).unwrap());
    std::fs::create_dir_all(root.join("samples/atlas")).unwrap();
    for (topo, a) in [(&b, &ab), (&s, &as_)] {
        std::fs::write(
            root.join(format!("samples/atlas/{}.uvatlas", topo.kind.name())),
            a.to_bytes(),
        )
        .unwrap();
        println!("{}: {:?}", topo.kind.name(), a.metrics(&topo.rest, &topo.faces));
    }
    for kind in KINDS {
        let (topo, a) = if kind.topology() == TopologyKind::Body {
            (&b, &ab)
        } else {
            (&s, &as_)
        };
        let p = GarmentParams::default_for(kind);
        let g = template::make(&m, topo, kind, &p, &[]).unwrap();
        // The texturing layout `drape garment make` writes too (the front and back pieces of the atlas).
        let uv = texture::atlas_layout(a, &g.vertices, &g.faces, &g.topology_faces, Some(&g.rest));
        file::write(&root.join("samples/garments"), &g, topo, Some(&p), &[], Some(&uv)).unwrap();
        let vals: Vec<f32> = g.rest.iter().flat_map(|p| p.to_array()).collect();
        let img = RasterPlan::new(a, &g, 512, 256).rasterize(&vals, 3);
        let fi = FloatImage {
            height: 512,
            width: 256,
            channels: 3,
            data: img.data.clone(),
        };
        let png = root.join(format!("samples/garments/{}.template.png", kind.name()));
        write_png(
            &png,
            &fi,
            [-0.7, 0.0, -0.4],
            [0.7, 1.7, 0.4],
            Some(&img.mask),
            [255, 255, 255],
        )
        .unwrap();
    }
}
