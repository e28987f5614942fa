//! Splitting the cloth's constraints into parts that threads can project at the same time.
//!
//! Gauss–Seidel projects constraints one after the other, each seeing the positions the previous ones
//! wrote, so it does not parallelise as it stands. The vertices are cut into `P` slabs along the rest
//! shape's longest axis; a constraint whose vertices all lie in one slab belongs to that part, the few
//! that straddle a cut go to a last, shared part. Parts touch disjoint vertices, so projecting them
//! concurrently is the same computation as projecting them one after the other: a pass is "every part
//! (in any order, or at once), then the shared constraints" forwards, and the mirror image backwards.
//! The result depends on `P`, never on the thread count, so runs are reproducible on any machine.

use std::ops::Range;

use glam::Vec3;

/// Constraints reordered as `[part 0 | part 1 | … | part P−1 | shared]`.
#[derive(Clone, Debug)]
pub struct Parts<T> {
    pub items: Vec<T>,
    /// P + 1 ranges into `items`: the parts, then the shared constraints.
    pub ranges: Vec<Range<usize>>,
}

impl<T> Parts<T> {
    /// The ranges of the independent parts (without the shared one).
    pub fn independent(&self) -> &[Range<usize>] {
        &self.ranges[..self.ranges.len() - 1]
    }

    /// The range of the constraints that straddle a cut.
    pub fn shared(&self) -> Range<usize> {
        self.ranges[self.ranges.len() - 1].clone()
    }
}

/// [V] the part of every vertex: `parts` slabs of equal vertex count along the longest axis of
/// `rest`'s bounding box (ties broken by index, so the split is deterministic).
pub fn vertex_parts(rest: &[Vec3], parts: usize) -> Vec<u32> {
    let parts = parts.max(1);
    let (lo, hi) = rest
        .iter()
        .fold((Vec3::splat(f32::MAX), Vec3::splat(f32::MIN)), |(l, h), p| {
            (l.min(*p), h.max(*p))
        });
    let extent = hi - lo;
    let axis = if extent.x >= extent.y && extent.x >= extent.z {
        0
    } else if extent.y >= extent.z {
        1
    } else {
        2
    };
    let mut order: Vec<u32> = (0..rest.len() as u32).collect();
    order.sort_by(|&a, &b| {
        rest[a as usize][axis]
            .total_cmp(&rest[b as usize][axis])
            .then(a.cmp(&b))
    });
    let mut part = vec![0u32; rest.len()];
    for (rank, &v) in order.iter().enumerate() {
        part[v as usize] = (rank * parts / rest.len().max(1)) as u32;
    }
    part
}

/// Sort `items` into parts by the parts of their vertices (`vertices_of` lists them); the order
/// within each part is kept.
pub fn split<T: Copy, const N: usize>(
    items: &[T],
    vertex_part: &[u32],
    parts: usize,
    vertices_of: impl Fn(&T) -> [u32; N],
) -> Parts<T> {
    let parts = parts.max(1);
    let mut buckets: Vec<Vec<T>> = vec![Vec::new(); parts + 1];
    for item in items {
        let vs = vertices_of(item);
        let first = vertex_part[vs[0] as usize];
        let bucket = if vs.iter().all(|&v| vertex_part[v as usize] == first) {
            first as usize
        } else {
            parts
        };
        buckets[bucket].push(*item);
    }
    let mut ranges = Vec::with_capacity(parts + 1);
    let mut out = Vec::with_capacity(items.len());
    for b in buckets {
        let start = out.len();
        out.extend(b);
        ranges.push(start..out.len());
    }
    Parts { items: out, ranges }
}

/// Positions as one part's projection loop sees them: read a vertex, move a vertex.
///
/// Shared between threads, so it holds a raw pointer. Safety rests on [`split`]: every constraint of
/// an independent part touches only the vertices of that part, and the parts' vertex sets are
/// disjoint, so no two threads ever read or write the same vertex while the parts run; the shared
/// constraints run alone. Values are only made inside [`pass`], which holds the positions' `&mut` for
/// its whole call and returns after every part is done.
pub struct PartPositions {
    ptr: *mut Vec3,
    len: usize,
}

// SAFETY: see the type's documentation: threads holding a `PartPositions` touch disjoint vertices.
unsafe impl Send for PartPositions {}
unsafe impl Sync for PartPositions {}

impl PartPositions {
    fn alias(&self) -> PartPositions {
        PartPositions {
            ptr: self.ptr,
            len: self.len,
        }
    }

    #[inline]
    pub fn get(&self, i: usize) -> Vec3 {
        assert!(i < self.len);
        // SAFETY: in bounds (checked), and no other thread touches vertex i (type documentation).
        unsafe { *self.ptr.add(i) }
    }

    #[inline]
    pub fn shift(&mut self, i: usize, by: Vec3) {
        assert!(i < self.len);
        // SAFETY: as in `get`.
        unsafe { *self.ptr.add(i) += by }
    }
}

/// One Gauss–Seidel pass over split constraints, `project(positions, constraints, multipliers)` per
/// run of constraints, `lambda` aligned with `parts.items`. Forwards: the independent parts (at once on
/// `pool`'s threads, else one after the other), then the shared constraints; backwards (`reverse`, for
/// symmetric sweeps) the mirror image: shared first. `project` itself must sweep its run backwards when
/// `reverse`. The result does not depend on `pool`.
pub fn pass<T: Sync>(
    p: &mut [Vec3],
    parts: &Parts<T>,
    lambda: &mut [f32],
    pool: Option<&rayon::ThreadPool>,
    reverse: bool,
    project: impl Fn(&mut PartPositions, &[T], &mut [f32]) + Sync,
) {
    assert_eq!(lambda.len(), parts.items.len());
    let base = PartPositions {
        ptr: p.as_mut_ptr(),
        len: p.len(),
    };
    // A method call, so the closures capture `base` (Sync) rather than its raw pointer field.
    let view = || base.alias();
    let shared = parts.shared();
    let (independent, shared_lambda) = lambda.split_at_mut(shared.start);
    let run_shared = |lambda: &mut [f32]| project(&mut view(), &parts.items[shared.clone()], lambda);
    if reverse {
        run_shared(shared_lambda);
    }
    let mut rest = independent;
    let mut jobs = Vec::with_capacity(parts.ranges.len());
    for r in parts.independent() {
        let (head, tail) = rest.split_at_mut(r.len());
        jobs.push((&parts.items[r.clone()], head));
        rest = tail;
    }
    let run = |(items, lambda): (&[T], &mut [f32])| project(&mut view(), items, lambda);
    match pool {
        Some(pool) if jobs.len() > 1 => {
            use rayon::prelude::*;
            pool.install(|| jobs.into_par_iter().with_max_len(1).for_each(run));
        }
        _ if reverse => jobs.into_iter().rev().for_each(run),
        _ => jobs.into_iter().for_each(run),
    }
    if !reverse {
        run_shared(shared_lambda);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parts_are_balanced_and_their_constraints_touch_only_their_vertices() {
        // A 20×10 grid, longest along x: two slabs of 100 vertices, cut between columns 9 and 10.
        let rest: Vec<Vec3> = (0..200)
            .map(|i| Vec3::new((i % 20) as f32, (i / 20) as f32, 0.0))
            .collect();
        let part = vertex_parts(&rest, 2);
        assert_eq!(part.iter().filter(|&&q| q == 0).count(), 100);
        assert!((0..200).all(|i| part[i] == u32::from(i % 20 >= 10)));
        let edges: Vec<[u32; 2]> = (0..200u32)
            .flat_map(|i| {
                let mut e = Vec::new();
                if i % 20 < 19 {
                    e.push([i, i + 1]);
                }
                if i / 20 < 9 {
                    e.push([i, i + 20]);
                }
                e
            })
            .collect();
        let parts = split(&edges, &part, 2, |e| *e);
        assert_eq!(parts.items.len(), edges.len());
        // Only the 10 horizontal edges across the cut are shared.
        assert_eq!(parts.shared().len(), 10);
        for (k, r) in parts.independent().iter().enumerate() {
            for e in &parts.items[r.clone()] {
                assert!(e.iter().all(|&v| part[v as usize] == k as u32));
            }
            // Order within a part is the input order.
            let idx: Vec<usize> = parts.items[r.clone()]
                .iter()
                .map(|e| edges.iter().position(|x| x == e).unwrap())
                .collect();
            assert!(idx.windows(2).all(|w| w[0] < w[1]));
        }
    }

    #[test]
    fn parallel_parts_give_the_serial_result() {
        let rest: Vec<Vec3> = (0..4000)
            .map(|i| Vec3::new(i as f32, (i * 7 % 13) as f32, 0.0))
            .collect();
        let part = vertex_parts(&rest, 4);
        let pairs: Vec<[u32; 2]> = (0..3999u32).map(|i| [i, i + 1]).collect();
        let parts = split(&pairs, &part, 4, |e| *e);
        // Each constraint pulls its two vertices together by a value depending on what it reads, so the
        // result depends on the order within a part and would expose any race.
        let project = |p: &mut PartPositions, items: &[[u32; 2]], lambda: &mut [f32]| {
            for (e, l) in items.iter().zip(lambda.iter_mut()) {
                let (a, b) = (e[0] as usize, e[1] as usize);
                let d = (p.get(b) - p.get(a)) * 0.25;
                p.shift(a, d);
                p.shift(b, -d * 0.5);
                *l += d.x;
            }
        };
        let pool = rayon::ThreadPoolBuilder::new().num_threads(4).build().unwrap();
        let (mut serial, mut parallel) = (rest.clone(), rest.clone());
        let (mut ls, mut lp) = (vec![0.0; parts.items.len()], vec![0.0; parts.items.len()]);
        for it in 0..20 {
            pass(&mut serial, &parts, &mut ls, None, it % 2 == 1, project);
            pass(&mut parallel, &parts, &mut lp, Some(&pool), it % 2 == 1, project);
        }
        assert_eq!(serial, parallel);
        assert_eq!(ls, lp);
        assert_ne!(serial, rest);
    }
}
