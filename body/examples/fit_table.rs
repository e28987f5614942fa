//! Prints the fit report of every built-in garment in every fit (development aid for issue 15 §0).
use drape_body::garment::ease::{FITS, measure};
use drape_body::garment::mesh::vertex_normals;
use drape_body::garment::parts::Landmarks;
use drape_body::garment::skirt::skirt_topology;
use drape_body::garment::template::{self, GarmentParams, KINDS};
use drape_body::garment::{Topology, TopologyKind};

fn main() {
    let m = drape_body::default_body::default_body().unwrap();
    let (b, s) = (Topology::body(&m), skirt_topology(&m).unwrap());
    let l = Landmarks::new(&m, &m.joints(&[])).unwrap();
    for kind in KINDS {
        let topo = if kind.topology() == TopologyKind::Body { &b } else { &s };
        let tn = vertex_normals(&topo.rest, &topo.faces);
        for fit in FITS {
            let p = GarmentParams::for_fit(kind, fit);
            let t = std::time::Instant::now();
            let g = template::make(&m, topo, kind, &p, &[]).unwrap();
            let ms = t.elapsed().as_secs_f32() * 1e3;
            let pick = |a: &[glam::Vec3]| g.vertices.iter().map(|&v| a[v as usize]).collect::<Vec<_>>();
            let parts: Vec<_> = g.vertices.iter().map(|&v| topo.parts[v as usize]).collect();
            if fit.name() == "regularx" {
                worst(&g);
            }
            if fit.name() == "regular" && kind.name() == "trousers" {
                crotch(&m, topo, &g);
            }
            let r = measure(&l, &g.rest, &pick(&topo.rest), &pick(&tn), &parts, &g.faces);
            let gap: Vec<String> = r
                .gap
                .iter()
                .map(|g| g.map_or("-".into(), |g| format!("{:.1}", g * 100.0)))
                .collect();
            println!(
                "{:12} {:8} gap cm {:?}  edges mm min {:.1} med {:.1} max {:.1}  flipped {}  {:.0} ms",
                kind.name(),
                fit.name(),
                gap,
                r.edge_min * 1e3,
                r.edge_median * 1e3,
                r.edge_max * 1e3,
                r.flipped,
                ms
            );
        }
    }
}

#[allow(dead_code)]
pub fn worst(g: &drape_body::garment::Garment) {
    let mut e: Vec<(f32, u32, u32)> = drape_body::garment::mesh::unique_edges(&g.faces)
        .iter()
        .map(|&(a, b)| (g.rest[a as usize].distance(g.rest[b as usize]), a, b))
        .collect();
    e.sort_by(|a, b| a.0.total_cmp(&b.0));
    for (l, a, b) in e.iter().take(6) {
        println!(
            "    {:.2} mm at {:?} (body vertices {} {})",
            l * 1e3,
            g.rest[*a as usize],
            g.vertices[*a as usize],
            g.vertices[*b as usize]
        );
    }
}

#[allow(dead_code)]
pub fn crotch(m: &drape_body::BodyModel, topo: &Topology, g: &drape_body::garment::Garment) {
    let cy = drape_body::garment::crotch_height(m);
    let tn = vertex_normals(&topo.rest, &topo.faces);
    println!("  crotch_y {cy}");
    for (i, &v) in g.vertices.iter().enumerate() {
        let b = topo.rest[v as usize];
        if b.x.abs() < 0.01 && (b.y - cy).abs() < 0.03 {
            println!(
                "   v{i} body {:.3?} n {:.2?} rest {:.3?} gap {:.3}",
                b,
                tn[v as usize],
                g.rest[i],
                (g.rest[i] - b).dot(tn[v as usize])
            );
        }
    }
}
