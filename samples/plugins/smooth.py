"""A drape graph stage in Python: Laplacian smoothing of the garment, per frame.

    [[stages]]
    kind = "process"
    name = "smooth"
    command = ["python3", "../plugins/smooth.py", "--strength", "0.5", "--iterations", "1"]

Each iteration moves every vertex `strength` of the way to the mean of its mesh neighbours:
p' = p + s * (mean(neighbours) - p). Place it before `post`, which pushes what smoothing moved into
the body back out and recomputes the normals.
"""
import argparse

import numpy as np

import drape_plugin


def neighbour_matrix(faces, n):
    """Row-normalised adjacency [n, n] as (rows, cols, weights) of the mesh's unique edges."""
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]).astype(np.int64)
    e = np.unique(np.sort(e, axis=1), axis=0)
    rows = np.concatenate([e[:, 0], e[:, 1]])
    cols = np.concatenate([e[:, 1], e[:, 0]])
    degree = np.bincount(rows, minlength=n).astype(np.float64)
    return rows, cols, degree


def smooth(points, adjacency, strength, iterations):
    rows, cols, degree = adjacency
    p = points.astype(np.float64)
    for _ in range(iterations):
        total = np.zeros_like(p)
        np.add.at(total, rows, p[cols])
        have = degree > 0
        mean = p.copy()
        mean[have] = total[have] / degree[have, None]
        p = p + strength * (mean - p)
    return p.astype(np.float32)


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--strength", type=float, default=0.5)
    ap.add_argument("--iterations", type=int, default=1)
    a = ap.parse_args()
    adjacency = {}  # per sequence id: its garment's neighbours, built once
    for seq, frame in drape_plugin.frames():
        if seq.id not in adjacency:
            adjacency[seq.id] = neighbour_matrix(seq.faces, len(seq.rest))
        frame.answer(smooth(frame.garment, adjacency[seq.id], a.strength, a.iterations))


if __name__ == "__main__":
    main()
