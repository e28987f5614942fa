"""The `drape` Python module (issue 16 §3), against the `drape` binary: the frames it streams as numpy
arrays are the points `drape run` writes to PC2 (read here from the published layout), a job runs and
resumes as `drape batch`, bad settings raise ValueError naming the setting, a broken input raises
drape.DrapeError naming the file, and Ctrl-C or closing early leaves no partial output.

Run by scripts/test.sh after `pip install .` into the test venv:  .venv/bin/pytest tests/python
"""
import json
import os
import pathlib
import struct
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import drape

REPO = pathlib.Path(__file__).resolve().parents[2]
BIN = REPO / "target" / "release" / "drape"
WALK = REPO / "samples" / "motions" / "humanoid3d_walk.txt"


def read_pc2(path):
    b = pathlib.Path(path).read_bytes()
    assert b[:12] == b"POINTCACHE2\0"
    n, s = struct.unpack("<i", b[16:20])[0], struct.unpack("<i", b[28:32])[0]
    return np.frombuffer(b[32:], "<f4").reshape(s, n, 3)


def cli(*args):
    subprocess.run([str(BIN), "--quiet", *map(str, args)], check=True, cwd=REPO)


@pytest.mark.parametrize("garment,mode", [("shorts", "baseline"), ("trousers", "model")])
def test_streamed_frames_are_the_points_drape_run_writes(tmp_path, garment, mode):
    extra = ["--baseline"] if mode == "baseline" else []
    cli("run", "--garment", garment, "--motion", WALK, "--frames", "3..9", "--with-body",
        "--out", tmp_path / "w.pc2", *extra)
    want_g, want_b = read_pc2(tmp_path / "w.pc2"), read_pc2(tmp_path / "w.body.pc2")
    stream = drape.drape(str(WALK), garment, frames="3..9", with_body=True, baseline=(mode == "baseline"))
    got = list(stream)
    assert [f.frame for f in got] == list(range(3, 9))
    assert got[0].sequence == f"humanoid3d_walk_{garment}"
    for i, f in enumerate(got):
        assert f.garment.dtype == np.float32 and f.garment.shape == want_g[i].shape
        np.testing.assert_array_equal(f.garment, want_g[i])
        np.testing.assert_array_equal(f.body, want_b[i])
        assert np.allclose(np.linalg.norm(f.normals, axis=1), 1.0, atol=1e-4)
    assert stream.garment_faces.shape[1] == 3 and stream.garment_faces.max() < want_g.shape[1]
    assert abs(got[1].time - got[0].time - 1 / 30) < 1e-9


def test_bad_settings_raise_value_errors_naming_them(tmp_path):
    for kwargs, word in [
        (dict(push_out_mm=1e6), "push_out_mm"),
        (dict(levels=0), "levels"),
        (dict(betas=[float("nan")]), "betas"),
        (dict(device="tpu"), "device"),
        (dict(out=[str(tmp_path / "x.abc")]), "x.abc"),
    ]:
        with pytest.raises(ValueError, match=word):
            drape.drape(str(WALK), "shorts", baseline=True, **kwargs)
    with pytest.raises(ValueError, match="poncho"):
        drape.drape(str(WALK), "poncho")
    with pytest.raises(ValueError, match="no such file"):
        drape.drape(str(tmp_path / "missing.bvh"), "shorts")
    assert list(tmp_path.iterdir()) == []


def test_a_broken_motion_raises_drape_error_naming_the_file(tmp_path):
    bad = tmp_path / "broken.bvh"
    bad.write_text("HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0\n")
    with pytest.raises(drape.DrapeError, match="broken.bvh"):
        list(drape.drape(str(bad), "shorts", baseline=True, out=[str(tmp_path / "o.pc2")]))
    assert not (tmp_path / "o.pc2").exists()


def test_closing_early_or_ctrl_c_leaves_no_partial_output(tmp_path):
    out = tmp_path / "long.pc2"
    # Closing after two frames of a long resampled walk.
    with drape.drape(str(WALK), "shorts", baseline=True, fps=240, out=[str(out)]) as s:
        for _, f in zip(range(2), s):
            assert f.garment.shape[1] == 3
    assert list(tmp_path.iterdir()) == [], list(tmp_path.iterdir())
    # Ctrl-C while iterating, as a user presses it: a real SIGINT into a Python process that streams a
    # long resampled walk (1,267 frames, about 4 s), sent once its first frame is out. The stream
    # raises KeyboardInterrupt, the graph is cancelled, nothing is left. (An in-process
    # `_thread.interrupt_main` from a timer thread needs the GIL to fire and once came too late on a
    # loaded CI machine: the whole walk was draped first.)
    child = subprocess.Popen(
        [sys.executable, "-c", CTRL_C_CHILD, str(WALK), str(out), '{"fps": 1000}'],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert child.stdout.readline().strip() == "first frame", child.communicate()
    child.send_signal(signal.SIGINT)
    stdout, stderr = child.communicate(timeout=60)
    assert child.returncode == 130 and "KeyboardInterrupt" in stdout, (child.returncode, stdout, stderr)
    assert list(tmp_path.iterdir()) == [], list(tmp_path.iterdir())


# The Ctrl-C cases' child: streams MOTION (baseline shorts) into OUT with the keyword arguments of the
# JSON object KWARGS, says when the first frame is out, and reports how the stream ended (130 for
# KeyboardInterrupt, as a shell would).
CTRL_C_CHILD = """
import json, signal, sys, drape
# Python installs its Ctrl-C handler only where SIGINT is not ignored at start, and a test run
# launched in the background (`cmd &` in a script) ignores it: take it back, as an interactive
# session has it (this is why the in-process version of this test once did not raise on CI).
signal.signal(signal.SIGINT, signal.default_int_handler)
try:
    kwargs = json.loads(sys.argv[3])
    for i, f in enumerate(drape.drape(sys.argv[1], "shorts", baseline=True, out=[sys.argv[2]], **kwargs)):
        if i == 0:
            print("first frame", flush=True)
except KeyboardInterrupt as e:
    print("KeyboardInterrupt", e, flush=True)
    sys.exit(130)
print("finished: the interrupt came after the last frame", flush=True)
"""


def test_ctrl_c_stops_a_stream_that_waits_on_a_stalled_stage(tmp_path):
    # A frame that does not come: a plugin stage (samples/plugins' protocol) that answers frame 0 and
    # then stalls for a minute. Python's own Ctrl-C handler cannot run while __next__ waits in Rust for
    # the next frame, so the stream must check for signals as it waits (python/src/lib.rs) and cancel
    # the graph, the stalled plugin with it: the interrupt ends the stream in seconds, not a minute.
    graph = tmp_path / "graph"
    graph.mkdir()
    (graph / "drape_plugin.py").write_bytes((REPO / "samples" / "plugins" / "drape_plugin.py").read_bytes())
    (graph / "stall.py").write_text(
        "import time, drape_plugin\n"
        "for seq, frame in drape_plugin.frames():\n"
        "    if frame.frame >= 1:\n"
        "        time.sleep(60)\n"
        "    frame.answer(frame.garment)\n")
    (graph / "graph.toml").write_text(
        'version = 1\n[[stages]]\nkind = "pose"\n[[stages]]\nkind = "network"\n[[stages]]\nkind = "skin"\n'
        '[[stages]]\nkind = "process"\nname = "stall"\ncommand = ["%s", "stall.py"]\ntimeout_s = 300\n'
        '[[stages]]\nkind = "post"\n' % sys.executable)
    out = tmp_path / "out"
    out.mkdir()
    child = subprocess.Popen(
        [sys.executable, "-c", CTRL_C_CHILD, str(WALK), str(out / "w.pc2"), json.dumps({"config": str(graph / "graph.toml")})],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert child.stdout.readline().strip() == "first frame", child.communicate()
    time.sleep(0.5)  # the stream is now waiting for frame 1
    started = time.monotonic()
    child.send_signal(signal.SIGINT)
    try:
        stdout, stderr = child.communicate(timeout=20)
    except subprocess.TimeoutExpired:
        child.kill()
        stdout, stderr = child.communicate()
        pytest.fail(f"Ctrl-C did not end a stream waiting on a stalled stage: {stdout!r} {stderr[-2000:]!r}")
    assert child.returncode == 130 and "KeyboardInterrupt" in stdout, (child.returncode, stdout, stderr)
    assert time.monotonic() - started < 20
    assert list(out.iterdir()) == [], list(out.iterdir())


def test_a_job_runs_and_resumes_as_drape_batch(tmp_path):
    job = tmp_path / "job.toml"
    job.write_text(f'out = "out"\nformats = ["pc2"]\ngarments = ["shorts", "trousers"]\nbaseline = true\n'
                   f'[[motions]]\npath = "{WALK}"\nframes = "0..4"\nname = "walk"\n')
    r = drape.run_job(str(job))
    assert r["items"] == 2 and sorted(r["draped"]) == ["walk_shorts", "walk_trousers"] and r["failed"] == {}
    assert read_pc2(tmp_path / "out" / "walk_shorts.pc2").shape[0] == 4
    r = drape.run_job(str(job))
    assert sorted(r["skipped"]) == ["walk_shorts", "walk_trousers"] and r["draped"] == []
    with pytest.raises(ValueError, match="push_out_mm"):
        job.write_text(job.read_text().replace("baseline = true", "baseline = true\npush_out_mm = -1.0"))
        drape.run_job(str(job))
