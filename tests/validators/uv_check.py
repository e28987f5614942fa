#!/usr/bin/env python3
"""The garment's texture coordinates in a drape USD and GLB cache equal the garment OBJ's own, corner by
corner (own OBJ parser; usd-core for the USD; own GLB parser, as gltf_readback.py); the body's UVs are
face-varying and inside the unit square.

usage: uv_check.py GARMENT.obj CACHE.usd[a|c] CACHE.glb

Prints a JSON report; exit status 1 on any mismatch.
"""
import json
import sys

import numpy as np
from pxr import Usd, UsdGeom

from gltf_readback import accessor, load


def obj_corners(path):
    """[3F] vertex index and [3F, 2] UV of every triangle corner (polygons fanned as drape does)."""
    vt, corners_v, corners_t = [], [], []
    for line in open(path):
        p = line.split()
        if not p:
            continue
        if p[0] == "vt":
            vt.append((float(p[1]), float(p[2])))
        elif p[0] == "f":
            vs = [int(s.split("/")[0]) - 1 for s in p[1:]]
            ts = [int(s.split("/")[1]) - 1 for s in p[1:]]
            for k in range(1, len(vs) - 1):
                corners_v += [vs[0], vs[k], vs[k + 1]]
                corners_t += [ts[0], ts[k], ts[k + 1]]
    return np.array(corners_v), np.array(vt, dtype=np.float32)[corners_t]


def fail(report, msg):
    report["error"] = msg
    print(json.dumps(report, indent=1))
    sys.exit(1)


def main():
    obj, usd, glb = sys.argv[1:4]
    cv, cuv = obj_corners(obj)
    report = {"corners": int(len(cv))}
    stage = Usd.Stage.Open(usd)
    meshes = {p.GetName(): p for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)}
    g = meshes["garment"]
    fvi = np.array(UsdGeom.Mesh(g).GetFaceVertexIndicesAttr().Get())
    if not np.array_equal(fvi, cv):
        fail(report, "USD faceVertexIndices differ from the OBJ's faces")
    st = UsdGeom.PrimvarsAPI(g).GetPrimvar("st")
    if st.GetInterpolation() != "faceVarying" or st.GetTypeName() != "texCoord2f[]":
        fail(report, f"st is {st.GetInterpolation()} {st.GetTypeName()}")
    uv = np.array(st.ComputeFlattened(), dtype=np.float32)
    report["usd_st_max_error"] = float(np.abs(uv - cuv).max())
    if report["usd_st_max_error"] > 0:
        fail(report, "USD st differs from the OBJ's vt")
    if "body" in meshes:
        b = UsdGeom.PrimvarsAPI(meshes["body"]).GetPrimvar("st")
        buv = np.array(b.ComputeFlattened())
        report["body_st_corners"] = int(len(buv))
        n = len(UsdGeom.Mesh(meshes["body"]).GetFaceVertexIndicesAttr().Get())
        if b.GetInterpolation() != "faceVarying" or len(buv) != n or buv.min() < 0 or buv.max() > 1:
            fail(report, "body st is not face-varying inside the unit square")

    doc, bin_ = load(glb)
    prim = next(m for m in doc["meshes"] if m["name"] == "garment")["primitives"][0]
    idx = accessor(doc, bin_, prim["indices"])[:, 0]
    tex = accessor(doc, bin_, prim["attributes"]["TEXCOORD_0"])
    # glTF's v runs down from the top: (u, 1 - v).
    want = np.stack([cuv[:, 0], 1.0 - cuv[:, 1]], 1)
    report["glb_texcoord_max_error"] = float(np.abs(tex[idx] - want).max())
    if report["glb_texcoord_max_error"] > 1e-6:
        fail(report, "GLB TEXCOORD_0 differs from the OBJ's vt")
    mat = prim.get("material")
    if mat is None or doc["materials"][mat]["pbrMetallicRoughness"]["baseColorTexture"]["texCoord"] != 0:
        fail(report, "no material samples the garment's TEXCOORD_0")
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
