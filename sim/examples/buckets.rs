use std::path::Path;
use drape_body::default_body::default_body;
use drape_body::garment::{file, skirt::skirt_topology};
use drape_sim::Collider;
fn main() {
    let model = default_body().unwrap();
    let topo = skirt_topology(&model).unwrap();
    let g = file::read(Path::new("samples/garments/dress.obj"), &topo).unwrap();
    let c = Collider::new(model.faces.clone(), model.num_vertices());
    let f = c.frame(model.template.clone()).unwrap();
    for r in [0.01f32, 0.02, 0.03] {
        let s = c.sweep(&f, &f, r);
        let n: usize = g.rest.iter().map(|p| s.candidates(*p).len()).sum();
        let hit = g.rest.iter().filter(|p| s.closest(**p, 0.0).is_some()).count();
        println!("radius {r}: mean bucket {:.1}, {hit}/{} within", n as f32 / g.rest.len() as f32, g.rest.len());
    }
    let e: f32 = model.faces.iter().map(|t| model.template[t[0] as usize].distance(model.template[t[1] as usize])).sum::<f32>() / model.faces.len() as f32;
    println!("mean edge {e}, {} triangles", model.faces.len());
}
