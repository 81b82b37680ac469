#!/usr/bin/env python3
"""Cross-check a synthetic session's C3D with another reader: the Python `c3d` package
(pip install c3d). Reads SESSION_DIR/markers.c3d, gathers POINT:LABELS, LABELS2, ... and
compares labels and every position with SESSION_DIR/markers.trc (our TRC writer).

Usage: scripts/check-c3d.py SESSION_DIR     (run by hand; the Rust tests do not need Python)
"""
import sys

import c3d
import numpy as np


def c3d_labels(reader):
    labels, k = [], 1
    while True:
        name = "POINT:LABELS" if k == 1 else f"POINT:LABELS{k}"
        p = reader.get(name)
        if p is None:
            break
        labels += [s.strip() for s in p.string_array]
        k += 1
    return labels[: reader.point_used]


def read_trc(path):
    lines = open(path).read().splitlines()
    names = [s for s in lines[3].split("\t")[2:] if s.strip()]
    rows = [l.split("\t") for l in lines[5:] if l.strip()]
    data = np.array([[float(v) if v.strip() else np.nan for v in r[2:2 + 3 * len(names)]] for r in rows])
    return names, data.reshape(len(rows), len(names), 3)


def main(session):
    with open(f"{session}/markers.c3d", "rb") as h:
        r = c3d.Reader(h)
        labels = c3d_labels(r)
        units = r.get("POINT:UNITS").string_value.strip()
        frames = [points.copy() for _, points, _ in r.read_frames()]
    pts = np.array(frames)  # frames x markers x 5 (x, y, z, residual, cameras)
    print(f"c3d {c3d.__version__}: {pts.shape[1]} points x {pts.shape[0]} frames, units {units!r}, "
          f"rate {r.point_rate}, scale {r.point_scale}, label parameters: "
          f"{[g for g in r.get('POINT').param_keys() if g.startswith('LABELS')]}")
    names, trc = read_trc(f"{session}/markers.trc")
    assert labels == names, "labels differ between the C3D (Python reader) and the TRC"
    invalid = pts[:, :, 3] < 0
    xyz = np.where(invalid[..., None], np.nan, pts[:, :, :3])
    both = ~np.isnan(trc)
    assert (np.isnan(xyz) == np.isnan(trc)).all(), "gaps differ"
    diff = np.abs(xyz[both] - trc[both])
    print(f"labels identical ({len(labels)}, first {labels[:3]}, last {labels[-3:]}); "
          f"max |C3D - TRC| = {diff.max():.3g} mm (float32 rounding), gaps: {int(invalid.sum())}")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "sessions/f1")
