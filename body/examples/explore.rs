use drape_body::default_body::default_body;
use drape_body::preview::{BODY_COLOUR, PreviewMesh, contact_sheet_meshes};
fn main() {
    let m = default_body().unwrap();
    let a: Vec<String> = std::env::args().collect();
    let mut frames = vec![];
    let meshes: Vec<(Vec<glam::Vec3>, Vec<[u32; 3]>)> = a[2..]
        .iter()
        .map(|p| drape_body::garment::mesh::read_obj(std::path::Path::new(p)).unwrap())
        .collect();
    for pair in meshes.chunks(2) {
        frames.push((
            glam::Vec3::ZERO,
            vec![
                PreviewMesh {
                    vertices: &pair[0].0,
                    faces: &pair[0].1,
                    colour: BODY_COLOUR,
                },
                PreviewMesh {
                    vertices: &pair[1].0,
                    faces: &pair[1].1,
                    colour: [0.85, 0.45, 0.35],
                },
            ],
        ));
    }
    let _ = &m;
    contact_sheet_meshes(&frames, glam::Quat::IDENTITY)
        .write_png(std::path::Path::new(&a[1]))
        .unwrap();
}
