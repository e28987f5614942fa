#!/usr/bin/env python3
"""Independent check of a drape USD cache with Pixar's usd-core.

usage: usd_check.py SIDECAR.json

The Rust test writes the cache plus a sidecar: JSON (metadata, topology, which fields each mesh has)
and a binary file with every sample it wrote, frame-major: for each frame, each mesh, each field,
float32 little-endian [n][3] (extent: [2][3]). This script opens the stage with usd-core and compares
stage metadata, topology, UVs, the time-sample list and every sample (bit-exact), recomputes extents
from the points, reads value-clip stages across chunk boundaries, and runs every registered
UsdValidation validator (0 errors required). Prints a JSON report; exit status 1 on any mismatch.
"""
import json
import sys

import numpy as np
from pxr import Sdf, Usd, UsdGeom, UsdValidation

FIELD_TYPES = {
    "points": "point3f[]",
    "extent": "float3[]",
    "normals": "normal3f[]",
    "velocities": "vector3f[]",
}


def main():
    side = json.load(open(sys.argv[1]))
    failures = []

    def check(ok, msg):
        if not ok:
            failures.append(msg)
        return ok

    stage = Usd.Stage.Open(side["stage"])
    check(stage is not None, "stage did not open")
    if stage is None:
        report(side, failures, [], [])
        return

    # Stage metadata.
    fps, start, end = side["fps"], side["start"], side["end"]
    check(stage.GetDefaultPrim().GetName() == side["root"], f"defaultPrim {stage.GetDefaultPrim().GetName()}")
    check(UsdGeom.GetStageUpAxis(stage) == "Y", f"upAxis {UsdGeom.GetStageUpAxis(stage)}")
    check(UsdGeom.GetStageMetersPerUnit(stage) == 1.0, f"metersPerUnit {UsdGeom.GetStageMetersPerUnit(stage)}")
    check(stage.GetTimeCodesPerSecond() == fps, f"timeCodesPerSecond {stage.GetTimeCodesPerSecond()}")
    check(stage.GetFramesPerSecond() == fps, f"framesPerSecond {stage.GetFramesPerSecond()}")
    check(stage.GetStartTimeCode() == start, f"startTimeCode {stage.GetStartTimeCode()}")
    check(stage.GetEndTimeCode() == end, f"endTimeCode {stage.GetEndTimeCode()}")

    times = [float(start + i) for i in range(side["frames"])]
    blob = np.fromfile(side["binary"], dtype="<f4")
    offset = 0
    per_frame = sum(
        (2 if f == "extent" else m["num_points"]) * 3 for m in side["meshes"] for f in m["fields"]
    )
    check(blob.size == per_frame * len(times), f"sidecar has {blob.size} floats, expected {per_frame * len(times)}")
    blob = blob.reshape(len(times), per_frame)

    checked_samples = 0
    for m in side["meshes"]:
        path = f"/{side['root']}/{m['name']}"
        prim = stage.GetPrimAtPath(path)
        if not check(prim.IsValid() and prim.GetTypeName() == "Mesh", f"{path}: no Mesh prim"):
            continue
        mesh = UsdGeom.Mesh(prim)
        check(list(mesh.GetFaceVertexCountsAttr().Get()) == m["counts"], f"{path}: faceVertexCounts differ")
        check(list(mesh.GetFaceVertexIndicesAttr().Get()) == m["indices"], f"{path}: faceVertexIndices differ")
        check(mesh.GetSubdivisionSchemeAttr().Get() == "none", f"{path}: subdivisionScheme")
        uv = m.get("uv")
        pv = UsdGeom.PrimvarsAPI(prim).GetPrimvar("st")
        if uv is None:
            check(not pv.HasValue(), f"{path}: unexpected primvars:st")
        else:
            check(pv.GetInterpolation() == uv["interp"], f"{path}: st interpolation {pv.GetInterpolation()}")
            check(str(pv.GetTypeName()) == "texCoord2f[]", f"{path}: st type {pv.GetTypeName()}")
            got = np.array(pv.Get(), dtype="<f4")
            check(np.array_equal(got.view("<u4"), np.array(uv["values"], dtype="<f4").view("<u4")), f"{path}: st values")
            if "indices" in uv:
                check(list(pv.GetIndices()) == uv["indices"], f"{path}: st indices")
        normals = mesh.GetNormalsAttr()
        if "normals" in m["fields"]:
            check(mesh.GetNormalsInterpolation() == "vertex", f"{path}: normals interpolation")
        attrs = {f: prim.GetAttribute(f) for f in m["fields"]}
        for f, a in attrs.items():
            check(str(a.GetTypeName()) == FIELD_TYPES[f], f"{path}.{f}: type {a.GetTypeName()}")
            ts = a.GetTimeSamples()
            check(list(ts) == times, f"{path}.{f}: time samples {list(ts)[:5]}... ({len(ts)}) != {len(times)} frames")
        for fi, t in enumerate(times):
            pts = None
            for f in m["fields"]:
                n = 2 if f == "extent" else m["num_points"]
                want = blob[fi, offset_of(side, m, f): offset_of(side, m, f) + n * 3].reshape(n, 3)
                got = attrs[f].Get(Usd.TimeCode(t))
                got = np.array(got, dtype="<f4") if got is not None else np.zeros((0, 3), "<f4")
                checked_samples += 1
                if not check(got.shape == want.shape and np.array_equal(got.view("<u4"), want.view("<u4")),
                             f"{path}.{f} @ {t}: values differ"):
                    continue
                if f == "points":
                    pts = got
                if f == "extent" and pts is not None:
                    ext = np.stack([pts.min(axis=0), pts.max(axis=0)])
                    check(np.array_equal(ext, got), f"{path}.extent @ {t}: not the points' bounds")
            # Boundable extent computed by usd-core itself from the points.
            if fi in (0, len(times) - 1):
                e = UsdGeom.Boundable.ComputeExtentFromPlugins(UsdGeom.Boundable(prim), Usd.TimeCode(t))
                a = attrs["extent"].Get(Usd.TimeCode(t))
                check(e is not None and np.array_equal(np.array(e, "<f4"), np.array(a, "<f4")),
                      f"{path}: ComputeExtentFromPlugins @ {t} = {e}, authored {a}")
        # Between-frame reads: held (STEP-like) within a clip, so the value at t+0.5 equals t's or t+1's.
        if len(times) > 1:
            mid = attrs["points"].Get(Usd.TimeCode(times[0] + 0.5))
            check(mid is not None and len(mid) == m["num_points"], f"{path}: no value between frames")

    clips = side.get("clips")
    if clips:
        api = Usd.ClipsAPI(stage.GetPrimAtPath(f"/{side['root']}"))
        assets = api.GetClipAssetPaths()
        check(len(assets) == clips["chunks"], f"{len(assets)} clip assets, expected {clips['chunks']}")
        check(api.GetClipManifestAssetPath().path != "", "no clip manifest")
        for a in assets:
            layer = Sdf.Layer.FindOrOpen(a.resolvedPath)
            check(layer is not None, f"clip {a.path} does not open")
            # Each chunk is a valid stage of its own, validators included.
            clip_errors, _ = validate(Usd.Stage.Open(a.resolvedPath))
            for e in clip_errors:
                failures.append(f"UsdValidation error in {a.path}: {e}")

    errors, warnings = validate(stage)
    for e in errors:
        failures.append(f"UsdValidation error: {e}")
    report(side, failures, errors, warnings, checked_samples)


def offset_of(side, mesh, field):
    off = 0
    for m in side["meshes"]:
        for f in m["fields"]:
            if m is mesh and f == field:
                return off
            off += (2 if f == "extent" else m["num_points"]) * 3
    raise KeyError(field)


def validate(stage):
    reg = UsdValidation.ValidationRegistry()
    ctx = UsdValidation.ValidationContext(reg.GetOrLoadAllValidators())
    errors, warnings = [], []
    for e in ctx.Validate(stage):
        msg = f"{e.GetName()}: {e.GetMessage()}"
        if e.GetType() == UsdValidation.ValidationErrorType.Error:
            errors.append(msg)
        elif e.GetType() == UsdValidation.ValidationErrorType.Warn:
            warnings.append(msg)
    return errors, warnings


def report(side, failures, errors, warnings, samples=0):
    out = {
        "stage": side["stage"],
        "ok": not failures,
        "samples_checked": samples,
        "validation_errors": errors,
        "validation_warnings": warnings,
        "failures": failures[:30],
        "n_failures": len(failures),
    }
    print(json.dumps(out, indent=1))
    sys.exit(0 if not failures else 1)


if __name__ == "__main__":
    main()
