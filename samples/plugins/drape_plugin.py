"""The drape-plugin protocol, version 1, for Python stages of the drape graph (`kind = "process"`
in a graph file; the protocol is documented in stages/src/plugin.rs).

Each message is a little-endian u32 length, a JSON header of that length, then the arrays the header
lists (`{"name", "dtype": "f32" | "u32", "shape"}`), little-endian, C order. A plugin is a loop:

    import drape_plugin
    for seq, frame in drape_plugin.frames():
        frame.answer(frame.garment + offset)       # [N, 3] float32, metres

`seq` has `faces` [F, 3] uint32 and `rest` [N, 3] (the garment's rest vertices), `name`, `fps`;
`frame` has `garment`, `normals` [N, 3], `body` [V, 3] (world space, metres, Y up), `frame` (the
motion's frame number) and `time` (s). Print diagnostics to stderr: stdout carries the protocol.
"""
import json
import struct
import sys

import numpy as np

PROTOCOL, VERSION = "drape-plugin", 1
_DTYPES = {"f32": "<f4", "u32": "<u4"}


def _read_exact(stream, n):
    data = stream.read(n)
    if len(data) != n:
        raise EOFError
    return data


def read_message(stream):
    """(header, {name: array}) of the next message, or None at the end of the stream."""
    try:
        (n,) = struct.unpack("<I", _read_exact(stream, 4))
    except EOFError:
        return None
    header = json.loads(_read_exact(stream, n))
    arrays = {}
    for a in header.get("arrays", []):
        dt = np.dtype(_DTYPES[a["dtype"]])
        count = int(np.prod(a["shape"], dtype=np.int64))
        arrays[a["name"]] = np.frombuffer(_read_exact(stream, count * dt.itemsize), dt).reshape(a["shape"])
    return header, arrays


def write_message(stream, header, arrays=()):
    """Send `header` with `arrays` [(name, ndarray)] (float32 or uint32)."""
    header = dict(header)
    packed = []
    for name, a in arrays:
        dtype = "u32" if a.dtype.kind in "ui" else "f32"
        a = np.ascontiguousarray(a, dtype=_DTYPES[dtype])
        packed.append(a)
        header.setdefault("arrays", []).append({"name": name, "dtype": dtype, "shape": list(a.shape)})
    text = json.dumps(header).encode()
    stream.write(struct.pack("<I", len(text)) + text)
    for a in packed:
        stream.write(a.tobytes())
    stream.flush()


class Sequence:
    def __init__(self, header, arrays):
        self.id, self.name, self.fps = header["id"], header["name"], header["fps"]
        self.garment_name = header.get("garment")
        self.faces, self.rest = arrays["faces"], arrays["rest"]


class Frame:
    def __init__(self, header, arrays, out):
        self.frame, self.time, self.sequence = header["frame"], header["time"], header["sequence"]
        self.garment, self.normals, self.body = arrays["garment"], arrays["normals"], arrays["body"]
        self._out = out

    def answer(self, garment):
        """The frame's new garment points, [N, 3] metres."""
        garment = np.asarray(garment, dtype=np.float32)
        if garment.shape != self.garment.shape:
            raise ValueError(f"answer of shape {garment.shape}, expected {self.garment.shape}")
        write_message(self._out, {"type": "frame", "frame": self.frame}, [("garment", garment)])


def frames(stdin=None, stdout=None):
    """Answer the hello, then yield (sequence, frame) for every frame until drape closes stdin."""
    stdin = stdin or sys.stdin.buffer
    stdout = stdout or sys.stdout.buffer
    hello = read_message(stdin)
    if hello is None:
        return
    header, _ = hello
    if header.get("protocol") != PROTOCOL or header.get("version") != VERSION:
        raise SystemExit(f"drape_plugin: protocol {header.get('protocol')} v{header.get('version')}, "
                         f"this helper speaks {PROTOCOL} v{VERSION}")
    write_message(stdout, {"type": "hello", "version": VERSION})
    sequences = {}
    while True:
        m = read_message(stdin)
        if m is None:
            return
        header, arrays = m
        if header["type"] == "sequence":
            sequences[header["id"]] = Sequence(header, arrays)
        elif header["type"] == "frame":
            yield sequences[header["sequence"]], Frame(header, arrays, stdout)
        else:
            raise SystemExit(f"drape_plugin: unknown message type {header['type']!r}")
