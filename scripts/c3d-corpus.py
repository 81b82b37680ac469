#!/usr/bin/env python3
"""Writes a corpus of C3D files in the layouts labs produce, with another writer than ours: the
Python `c3d` package (PyPI; `scripts/setup` installs it). Read by `tests/c3d_corpus.rs`.

The package writes Intel files only (float or integer points, analog channels, residuals, camera
masks, TRIAL:ACTUAL_START/END_FIELD and POINT:LONG_FRAMES past 65,535 frames). Each Intel file
is transcoded here into the DEC layout (VAX F-floating reals) and the SGI/MIPS layout (big-endian)
by walking its header, parameter records and frames; the package's own reader, which reads all
three processor types, must then read every transcoded file back to exactly the Intel values.

For every file NAME.c3d, NAME.expect holds what the package's reader saw:
    labels L1 L2 ...
    rate R
    units U
    scale S
    first F
    frames N
    analog A          (analog samples per frame)
    point f m x y z residual cameras     (invalid points: residual -1, x y z nan)
with every point for the short files and a sample of frames for the long one.

Usage: scripts/c3d-corpus.py OUTDIR
"""
import io
import os
import struct
import sys
import warnings

import c3d
import numpy as np

INTEL, DEC, SGI = 84, 85, 86

# c3d 0.6.0 reads a scalar DEC real of 0 (a parameter, the header's scale or rate) as
# -1.7e38: its DEC_to_IEEE decrements the exponent without checking for zero (the array
# version, used for frames, does check). Zero is exponent 0 in VAX F-floating; read it as 0.
_dec_to_ieee = c3d.c3d.DEC_to_IEEE


def _dec_to_ieee_zero_safe(uint_32):
    if (int(uint_32) >> 7) & 0xFF == 0:
        return 0.0
    return _dec_to_ieee(uint_32)


c3d.c3d.DEC_to_IEEE = _dec_to_ieee_zero_safe
LABELS = ["Head1", "Head2", "Head3", "Head4", "LUL", "RUL", "LLL", "RLL", "LMOUTH", "RMOUTH",
          "CHIN", "UT1", "LT1", "NOSE"]


def ieee_to_dec(raw4):
    """Four little-endian IEEE bytes as VAX F-floating bytes (exponent + 2, words swapped)."""
    bits, = struct.unpack("<I", raw4)
    exp = (bits >> 23) & 0xFF
    if exp == 0 or bits & 0x7FFFFFFF == 0:
        return b"\0\0\0\0"
    assert exp + 2 <= 0xFF, "not representable as a DEC real"
    dec = (bits & 0x807FFFFF) | ((exp + 2) << 23)
    c = struct.pack("<I", dec)
    return bytes([c[2], c[3], c[0], c[1]])


def conv16(raw2, proc):
    return raw2[::-1] if proc == SGI else raw2


def conv32f(raw4, proc):
    if proc == SGI:
        return raw4[::-1]
    if proc == DEC:
        return ieee_to_dec(raw4)
    return raw4


def transcode(data, proc):
    """The Intel file `data` rewritten for processor `proc`."""
    b = bytearray(data)
    out = bytearray(data)

    def w16(at):
        out[at:at + 2] = conv16(bytes(b[at:at + 2]), proc)

    def w32(at):
        out[at:at + 4] = conv32f(bytes(b[at:at + 4]), proc)

    # Header: words 2-10 and 11 are integers, the scale (bytes 12-15) and rate (20-23) reals,
    # words 150-152 integers, 18 event times reals from byte 304.
    for at in (2, 4, 6, 8, 10, 16, 18, 298, 300, 302):
        w16(at)
    for at in (12, 20):
        w32(at)
    for k in range(18):
        w32(304 + 4 * k)
    start = (b[0] - 1) * 512
    blocks = b[start + 2]
    out[start + 3] = proc
    end = start + 512 * blocks
    at = start + 4
    while at + 2 <= end:
        n = abs(struct.unpack("b", b[at:at + 1])[0])
        gid = struct.unpack("b", b[at + 1:at + 2])[0]
        if n == 0 or gid == 0:
            break
        name_end = at + 2 + n
        offset, = struct.unpack("<h", b[name_end:name_end + 2])
        w16(name_end)
        if gid > 0:
            body = name_end + 2
            kind = struct.unpack("b", b[body:body + 1])[0]
            nd = b[body + 1]
            dims = list(b[body + 2:body + 2 + nd])
            count = int(np.prod(dims)) if nd else 1
            d0 = body + 2 + nd
            if kind == 2:
                for k in range(count):
                    w16(d0 + 2 * k)
            elif kind == 4:
                for k in range(count):
                    w32(d0 + 4 * k)
        if offset == 0:
            break
        at = name_end + offset
    # Frames: words of the point type, points then analog samples.
    reader = c3d.Reader(io.BytesIO(data))
    is_float = reader.point_scale < 0
    words = (4 * int(reader.point_used) + int(reader.header.analog_count)) * int(reader.frame_count)
    d = (reader.header.data_block - 1) * 512
    if is_float:
        for k in range(words):
            w32(d + 4 * k)
    elif proc == SGI:
        arr = np.frombuffer(bytes(b[d:d + 2 * words]), dtype="<i2").astype(">i2")
        out[d:d + 2 * words] = arr.tobytes()
    return bytes(out)


def read_all(data):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = c3d.Reader(io.BytesIO(data))
        frames = [p.copy() for _, p, _ in r.read_frames()]
    return r, np.array(frames)


def make(n_frames, scale, rng, analog_channels, analog_per_frame, long=False):
    rate = 120.0
    w = c3d.Writer(point_rate=rate, analog_rate=rate * analog_per_frame, point_scale=scale)
    labels = LABELS[:2] if long else LABELS
    n = len(labels)
    w.set_point_labels(labels)
    if analog_channels:
        w.set_analog_labels([f"EMG{k}" for k in range(analog_channels)])
    mag = abs(scale)
    frames = []
    for f in range(n_frames):
        pts = np.zeros((n, 5), np.float32)
        t = f / rate
        for m in range(n):
            pts[m, :3] = [100 + 10 * m + 5 * np.sin(t + m), -50 + 3 * m + (f % 97) * 0.25,
                          800 - 7 * m + 2 * np.cos(3 * t)]
            if not long:
                pts[m, :3] += rng.normal(0, 0.3, 3)
        if scale > 0:
            pts[:, :3] = np.round(pts[:, :3] / mag) * mag
        pts[:, 3] = rng.integers(0, 200, n) * mag  # residual: an 8-bit count of |scale| units
        pts[:, 4] = rng.integers(0, 128, n)  # camera mask, bits 0-6
        gap = rng.random(n) < (0.0005 if long else 0.08)
        pts[gap, 3] = -1
        pts[gap, :3] = 0
        analog = rng.normal(0, 100, (analog_channels, analog_per_frame)).astype(np.float32)
        if scale > 0:
            analog = np.round(analog)
        frames.append((pts, analog))
    w.add_frames(frames)
    buf = io.BytesIO()
    w.write(buf)
    return buf.getvalue()


def expect(r, pts, sample=None):
    lines = ["labels " + " ".join(s.strip() for s in r.point_labels),
             f"rate {float(r.point_rate)!r}",
             f"units {r.get('POINT:UNITS').string_value.strip()}",
             f"scale {float(r.point_scale)!r}",
             f"first {r.first_frame}",
             f"frames {len(pts)}",
             f"analog {r.header.analog_count}"]
    idx = range(len(pts)) if sample is None else sample
    for f in idx:
        for m in range(pts.shape[1]):
            x, y, z, res, cam = (float(v) for v in pts[f, m])
            if res < 0:
                x = y = z = float("nan")
            lines.append(f"point {f} {m} {x!r} {y!r} {z!r} {res!r} {int(cam)}")
    return "\n".join(lines) + "\n"


def main(out):
    os.makedirs(out, exist_ok=True)
    rng = np.random.default_rng(15)
    sources = {
        # name: (bytes, sampled frames or None for all)
        "float": (make(40, -1.0, rng, 3, 2), None),
        "int": (make(40, 0.05, rng, 2, 4), None),
        "float-noanalog": (make(25, -1.0, rng, 0, 0), None),
        "int-long": (make(70_000, 0.1, rng, 0, 0, long=True),
                     [0, 1, 65_534, 65_535, 65_536, 69_999]),
    }
    written = []
    for name, (intel, sample) in sources.items():
        r0, p0 = read_all(intel)
        for proc, tag in ((INTEL, "intel"), (DEC, "dec"), (SGI, "sgi")):
            data = intel if proc == INTEL else transcode(intel, proc)
            r, p = read_all(data)
            assert r.proc_type == {INTEL: "INTEL", DEC: "DEC", SGI: "MIPS"}[proc], r.proc_type
            assert p.shape == p0.shape, (tag, name, p.shape, p0.shape)
            assert np.array_equal(p, p0), f"{tag}-{name}: the package reads other values"
            assert r.point_rate == r0.point_rate and r.point_scale == r0.point_scale
            assert r.frame_count == r0.frame_count and r.first_frame == r0.first_frame
            stem = f"{tag}-{name}"
            with open(os.path.join(out, stem + ".c3d"), "wb") as h:
                h.write(data)
            with open(os.path.join(out, stem + ".expect"), "w") as h:
                h.write(expect(r, p, sample))
            written.append(f"{stem} ({len(p)} frames, {p.shape[1]} points, scale {r.point_scale:g}, "
                           f"{r.header.analog_count} analog/frame)")
    print(f"c3d {c3d.__version__}: wrote {len(written)} files to {out}: " + "; ".join(written))


if __name__ == "__main__":
    main(sys.argv[1])
