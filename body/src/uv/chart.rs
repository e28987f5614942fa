//! Cutting the atlas surface into its two charts (front, back), each a topological disk.
//!
//! A first labelling (front/back per face) comes from the geometry; here it is cleaned until each half
//! is one disk, which the flattening needs: faces with two or three neighbours of the other half switch
//! sides (saw-teeth along the seam), stray islands join the other half, and a vertex where a half's
//! faces meet only at that vertex (a pinch) gets its smaller fan moved to the other half. Then each half
//! must be connected with one boundary loop and Euler characteristic 1.

use std::collections::HashMap;

use crate::uv::atlas::NO_HALF;

/// One half of the atlas surface.
#[derive(Clone, Debug)]
pub struct Chart {
    /// Topology faces of the chart.
    pub faces: Vec<u32>,
    /// The boundary loop, topology vertex ids, counter-clockwise seen from outside.
    pub boundary: Vec<u32>,
    /// [boundary.len()] whether edge `boundary[i] → boundary[i + 1]` is a rim of the atlas surface
    /// (neck, wrists, ankles, tube ends) rather than the seam to the other half.
    pub rim: Vec<bool>,
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ChartError {
    #[error("edge {0}–{1} is used twice in the same direction (non-manifold or inconsistently oriented mesh)")]
    NonManifold(u32, u32),
    #[error("the {half} half is empty")]
    Empty { half: &'static str },
    #[error("the {half} half is not a disk: {loops} boundary loops, Euler characteristic {euler}")]
    NotADisk {
        half: &'static str,
        loops: usize,
        euler: i64,
    },
}

fn half_name(h: u8) -> &'static str {
    if h == 0 { "front" } else { "back" }
}

/// Clean `label` [F] (0 front, 1 back, [`NO_HALF`] left out) so both halves are disks, and return them.
pub fn split(faces: &[[u32; 3]], label: &mut [u8]) -> Result<[Chart; 2], ChartError> {
    // Directed edge → face, over the faces in the atlas.
    let mut edge: HashMap<(u32, u32), u32> = HashMap::new();
    for (f, t) in faces.iter().enumerate() {
        if label[f] == NO_HALF {
            continue;
        }
        for k in 0..3 {
            let e = (t[k], t[(k + 1) % 3]);
            if edge.insert(e, f as u32).is_some() {
                return Err(ChartError::NonManifold(e.0, e.1));
            }
        }
    }
    // [F][3] the face across each edge (u32::MAX at the rim).
    let across: Vec<[u32; 3]> = faces
        .iter()
        .map(|t| std::array::from_fn(|k| *edge.get(&(t[(k + 1) % 3], t[k])).unwrap_or(&u32::MAX)))
        .collect();
    let mut vertex_faces: HashMap<u32, Vec<u32>> = HashMap::new();
    for (f, t) in faces.iter().enumerate() {
        if label[f] != NO_HALF {
            t.iter()
                .for_each(|&v| vertex_faces.entry(v).or_default().push(f as u32));
        }
    }
    for _round in 0..20 {
        let mut changed = smooth(label, &across);
        changed |= drop_islands(label, &across);
        changed |= unpinch(faces, label, &across, &vertex_faces);
        if !changed {
            break;
        }
    }
    let chart = |h: u8| -> Result<Chart, ChartError> {
        let cf: Vec<u32> = (0..faces.len() as u32).filter(|&f| label[f as usize] == h).collect();
        if cf.is_empty() {
            return Err(ChartError::Empty { half: half_name(h) });
        }
        // Boundary: directed edges whose reverse is not in this half.
        let mut next: HashMap<u32, (u32, bool)> = HashMap::new();
        let mut nb = 0usize;
        let mut verts = std::collections::HashSet::new();
        let mut edges = std::collections::HashSet::new();
        for &f in &cf {
            let t = faces[f as usize];
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                verts.insert(a);
                edges.insert((a.min(b), a.max(b)));
                let o = across[f as usize][k];
                if o == u32::MAX || label[o as usize] != h {
                    nb += 1;
                    next.insert(a, (b, o == u32::MAX || label[o as usize] == NO_HALF));
                }
            }
        }
        let euler = verts.len() as i64 - edges.len() as i64 + cf.len() as i64;
        let not_disk = |loops| ChartError::NotADisk {
            half: half_name(h),
            loops,
            euler,
        };
        // A vertex with two outgoing boundary edges (a pinch) would have collapsed `next`.
        if next.len() != nb || nb == 0 {
            return Err(not_disk(usize::from(nb > 0) + 1));
        }
        let start = *next.keys().min().unwrap_or(&0);
        let (mut boundary, mut rim) = (Vec::new(), Vec::new());
        let mut v = start;
        loop {
            let (w, r) = next[&v];
            boundary.push(v);
            rim.push(r);
            v = w;
            if v == start || boundary.len() > nb {
                break;
            }
        }
        if boundary.len() != nb || euler != 1 {
            return Err(not_disk(if boundary.len() == nb { 1 } else { 2 }));
        }
        Ok(Chart {
            faces: cf,
            boundary,
            rim,
        })
    };
    Ok([chart(0)?, chart(1)?])
}

/// Faces with at least two edge-neighbours in the other half switch sides. True if any did.
fn smooth(label: &mut [u8], across: &[[u32; 3]]) -> bool {
    let mut changed = false;
    for _ in 0..50 {
        let mut any = false;
        for f in 0..label.len() {
            let h = label[f];
            if h == NO_HALF {
                continue;
            }
            let other = across[f]
                .iter()
                .filter(|&&o| o != u32::MAX && label[o as usize] != NO_HALF && label[o as usize] != h)
                .count();
            if other >= 2 {
                label[f] = 1 - h;
                any = true;
            }
        }
        changed |= any;
        if !any {
            break;
        }
    }
    changed
}

/// Every connected piece of a half but its largest joins the other half. True if any did.
fn drop_islands(label: &mut [u8], across: &[[u32; 3]]) -> bool {
    let nf = label.len();
    let mut comp = vec![u32::MAX; nf];
    let mut sizes = Vec::new();
    for s in 0..nf {
        if label[s] == NO_HALF || comp[s] != u32::MAX {
            continue;
        }
        let id = sizes.len() as u32;
        let mut stack = vec![s];
        comp[s] = id;
        let mut n = 0;
        while let Some(f) = stack.pop() {
            n += 1;
            for &o in &across[f] {
                if o != u32::MAX && comp[o as usize] == u32::MAX && label[o as usize] == label[s] {
                    comp[o as usize] = id;
                    stack.push(o as usize);
                }
            }
        }
        sizes.push((n, label[s]));
    }
    let mut largest = [u32::MAX; 2];
    for (id, (n, h)) in sizes.iter().enumerate() {
        let l = &mut largest[*h as usize];
        if *l == u32::MAX || sizes[*l as usize].0 < *n {
            *l = id as u32;
        }
    }
    let mut changed = false;
    for f in 0..nf {
        if label[f] != NO_HALF && comp[f] != largest[label[f] as usize] {
            label[f] = 1 - label[f];
            changed = true;
        }
    }
    changed
}

/// At a vertex where one half's faces form several fans (joined only through the vertex), the smaller
/// fans move to the other half. True if any did.
fn unpinch(faces: &[[u32; 3]], label: &mut [u8], across: &[[u32; 3]], vertex_faces: &HashMap<u32, Vec<u32>>) -> bool {
    let mut changed = false;
    let mut keys: Vec<&u32> = vertex_faces.keys().collect();
    keys.sort();
    for v in keys {
        let around = &vertex_faces[v];
        for h in 0..2u8 {
            let mine: Vec<u32> = around.iter().copied().filter(|&f| label[f as usize] == h).collect();
            // Fans: faces of this half around v joined across edges that contain v.
            let mut fan = vec![usize::MAX; mine.len()];
            let mut sizes = Vec::new();
            for s in 0..mine.len() {
                if fan[s] != usize::MAX {
                    continue;
                }
                let id = sizes.len();
                fan[s] = id;
                let mut stack = vec![s];
                let mut n = 0;
                while let Some(i) = stack.pop() {
                    n += 1;
                    let f = mine[i] as usize;
                    for k in 0..3 {
                        let (a, b) = (faces[f][k], faces[f][(k + 1) % 3]);
                        if a != *v && b != *v {
                            continue;
                        }
                        let o = across[f][k];
                        if let Some(j) = mine.iter().position(|&m| m == o)
                            && fan[j] == usize::MAX
                        {
                            fan[j] = id;
                            stack.push(j);
                        }
                    }
                }
                sizes.push(n);
            }
            if sizes.len() > 1 {
                let keep = (0..sizes.len())
                    .max_by_key(|&i| (sizes[i], usize::MAX - i))
                    .unwrap_or(0);
                for (i, &f) in mine.iter().enumerate() {
                    if fan[i] != keep {
                        label[f as usize] = 1 - h;
                        changed = true;
                    }
                }
            }
        }
    }
    changed
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A closed cube-like surface: an n × n × n grid box (quads split in two), CCW from outside.
    fn box_mesh(n: usize) -> (Vec<glam::Vec3>, Vec<[u32; 3]>) {
        let mut verts: Vec<glam::Vec3> = Vec::new();
        let mut index: HashMap<[i32; 3], u32> = HashMap::new();
        let mut id = |p: [i32; 3], verts: &mut Vec<glam::Vec3>| {
            *index.entry(p).or_insert_with(|| {
                verts.push(glam::Vec3::new(p[0] as f32, p[1] as f32, p[2] as f32));
                verts.len() as u32 - 1
            })
        };
        let mut faces = Vec::new();
        let n = n as i32;
        for axis in 0..3 {
            for side in [0, n] {
                let (u, w) = ((axis + 1) % 3, (axis + 2) % 3);
                for i in 0..n {
                    for j in 0..n {
                        let p = |a: i32, b: i32| {
                            let mut q = [0; 3];
                            q[axis] = side;
                            q[u] = a;
                            q[w] = b;
                            q
                        };
                        let q = [p(i, j), p(i + 1, j), p(i + 1, j + 1), p(i, j + 1)].map(|q| id(q, &mut verts));
                        // Outward normal along +axis at side n: (u, w) is right-handed with axis.
                        if side == n {
                            faces.push([q[0], q[1], q[2]]);
                            faces.push([q[0], q[2], q[3]]);
                        } else {
                            faces.push([q[0], q[2], q[1]]);
                            faces.push([q[0], q[3], q[2]]);
                        }
                    }
                }
            }
        }
        (verts, faces)
    }

    #[test]
    fn a_box_cut_by_a_plane_gives_two_disks_and_islands_are_merged() {
        let (v, faces) = box_mesh(4);
        // Front = z above the middle, with a stray back face in the front and a front one in the back.
        let mut label: Vec<u8> = faces
            .iter()
            .map(|t| u8::from(t.iter().map(|&i| v[i as usize].z).sum::<f32>() < 6.0))
            .collect();
        let euler_count = |label: &[u8], h: u8| label.iter().filter(|&&l| l == h).count();
        let top = faces
            .iter()
            .position(|t| t.iter().all(|&i| v[i as usize].z == 4.0))
            .unwrap();
        label[top] = 1;
        let [front, back] = split(&faces, &mut label).unwrap();
        assert_eq!(label[top], 0, "the island went back");
        assert_eq!(front.faces.len() + back.faces.len(), faces.len());
        assert_eq!(euler_count(&label, 0), front.faces.len());
        // Closed surface: the seam is all there is, no rim; both loops run the same seam in opposite
        // directions.
        assert!(front.rim.iter().chain(&back.rim).all(|r| !r));
        assert_eq!(front.boundary.len(), back.boundary.len());
        let fb: std::collections::HashSet<u32> = front.boundary.iter().copied().collect();
        assert!(back.boundary.iter().all(|b| fb.contains(b)));
    }

    #[test]
    fn a_half_that_is_an_annulus_is_refused() {
        let (v, faces) = box_mesh(4);
        // Caps out of the atlas; the band around the middle cut by a horizontal plane: both halves are
        // annuli (a rim loop and the seam loop each).
        let mut label: Vec<u8> = faces
            .iter()
            .map(|t| {
                let z = t.iter().map(|&i| v[i as usize].z).sum::<f32>() / 3.0;
                if z <= 0.0 || z >= 4.0 {
                    NO_HALF
                } else {
                    u8::from(z < 2.0)
                }
            })
            .collect();
        let err = split(&faces, &mut label).unwrap_err();
        assert_eq!(
            err,
            ChartError::NotADisk {
                half: "front",
                loops: 2,
                euler: 0
            }
        );
        // With nothing in the front the front is reported empty.
        label.iter_mut().filter(|l| **l == 0).for_each(|l| *l = 1);
        assert_eq!(
            split(&faces, &mut label).unwrap_err(),
            ChartError::Empty { half: "front" }
        );
    }
}
