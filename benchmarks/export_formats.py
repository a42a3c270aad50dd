"""ParaView export formats for a 10^5-point run: file size and write time (meshio writers).

    python benchmarks/export_formats.py [--points 100000] [--frames 5]

Compares, for the same particle fields as `jmpm export` writes (positions, displacement,
pressure, four stress components, volume) on a synthetic run of the given size:
* VTU per frame, binary and zlib-compressed (what `jmpm export` writes) + a .pvd collection;
* VTU per frame, ASCII (the size class of a hand-written writer);
* XDMF time series with an HDF5 heavy-data file (meshio.xdmf.TimeSeriesWriter): one mesh for all
  frames, so the material points cannot move (ParaView would have to warp by the displacement).
Reports MB and seconds per frame: why `jmpm export` writes binary, compressed VTU.
"""

import argparse
import os
import shutil
import tempfile
import time

import meshio
import numpy as np


def fields(n, i, rng):
    x = rng.uniform(0, 20, (n, 2))
    pts = np.zeros((n, 3))
    pts[:, :2] = x
    u = np.zeros((n, 3))
    u[:, :2] = 1e-3 * i * np.sin(x)
    s = -50.0 * rng.random((n, 4))
    data = {"displacement": u, "p": 50.0 * np.exp(-x[:, 1] / 5) * (1 + 0.01 * i), "sigma_xx": s[:, 0],
            "sigma_yy": s[:, 1], "sigma_xy": s[:, 2], "sigma_zz": s[:, 3], "volume": np.full(n, 0.0156)}
    return pts, data


def size_mb(folder):
    return sum(os.path.getsize(os.path.join(folder, f)) for f in os.listdir(folder)) / 1e6


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--points", type=int, default=100_000)
    ap.add_argument("--frames", type=int, default=5)
    a = ap.parse_args()
    rng = np.random.default_rng(0)
    frames = [fields(a.points, i, rng) for i in range(a.frames)]
    verts = np.arange(a.points)[:, None]
    rows = []
    for label, kw in (("vtu binary zlib", dict(binary=True, compression="zlib")), ("vtu ascii", dict(binary=False))):
        d = tempfile.mkdtemp()
        t0 = time.perf_counter()
        for i, (pts, data) in enumerate(frames):
            meshio.vtu.write(os.path.join(d, f"p_{i:05d}.vtu"), meshio.Mesh(pts, [("vertex", verts)], point_data=data),
                             **kw)
        rows.append((label, size_mb(d), (time.perf_counter() - t0) / a.frames))
        shutil.rmtree(d)
    d = tempfile.mkdtemp()
    here = os.getcwd()
    os.chdir(d)  # meshio writes the heavy-data .h5 into the working directory
    t0 = time.perf_counter()
    with meshio.xdmf.TimeSeriesWriter("particles.xdmf") as w:
        w.write_points_cells(frames[0][0], [("vertex", verts)])
        for i, (_, data) in enumerate(frames):  # XDMF time series: one mesh, fields per step
            w.write_data(float(i), point_data=data)
    rows.append(("xdmf + h5 (fixed points)", size_mb(d), (time.perf_counter() - t0) / a.frames))
    os.chdir(here)
    shutil.rmtree(d)
    print(f"{a.points} points, {a.frames} frames")
    for label, mb, s in rows:
        print(f"  {label:28s} {mb / a.frames:8.2f} MB/frame  {s:7.3f} s/frame")


if __name__ == "__main__":
    main()
