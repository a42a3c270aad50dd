"""Checkerboard index of the cell pressures in 2-D, down to the low-permeability corner.

    python benchmarks/checkerboard.py [--t-end 60]

strip_footing (the load edge is where Q1-P0 pressures would checkerboard first) with k from the
paper's 5.52e-5 m/s down to 1e-10 m/s (practically undrained over the run).  The index is
|sum (-1)^(i+j) p_E| / sum |p_E| over the active cells (0 smooth, 1 a pure checkerboard), and, as a
local measure, the largest |second difference across a cell| / (largest |p|) in x and in y.
"""

import argparse
import json

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np

import jmpm


def indices(p, active):
    p = np.where(active, p, 0.0)
    j, i = np.indices(p.shape)
    glob = abs(np.sum((-1.0) ** (i + j) * p)) / max(np.sum(np.abs(p)), 1e-300)
    # a local checkerboard: p_i - (p_{i-1} + p_{i+1}) / 2 alternating in sign, where all three are active
    both_x = active[:, 1:-1] & active[:, :-2] & active[:, 2:]
    both_y = active[1:-1, :] & active[:-2, :] & active[2:, :]
    dx = np.where(both_x, p[:, 1:-1] - 0.5 * (p[:, :-2] + p[:, 2:]), 0.0)
    dy = np.where(both_y, p[1:-1, :] - 0.5 * (p[:-2, :] + p[2:, :]), 0.0)
    # alternating second differences (a checkerboard) vs smooth curvature: sign flips between neighbours
    flip_x = np.mean((dx[:, 1:] * dx[:, :-1]) < 0) if dx.size else 0.0
    pmax = max(np.max(np.abs(p)), 1e-300)
    return dict(global_index=float(glob), max_second_difference=float(max(np.abs(dx).max(), np.abs(dy).max()) / pmax),
                sign_flip_fraction_x=float(flip_x))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--t-end", type=float, default=60.0)
    a = ap.parse_args()
    for k in (5.52e-5, 1e-7, 1e-10):
        scene = jmpm.scenes.strip_footing(dt="auto", t_end=a.t_end, output_interval=a.t_end / 2, save_fields=True)
        r = jmpm.simulate(jmpm.Params(k=k), scene)
        nx, ny = scene.grid.shape
        p = np.asarray(r.fields["p_cell"][-1]).reshape(ny, nx)
        active = p != 0.0
        print(json.dumps(dict(k=k, t=a.t_end, p_max_kPa=float(np.abs(p).max()), **indices(p, active),
                              cg_iterations_per_step=round(r.cg_iterations_per_step, 2))), flush=True)


if __name__ == "__main__":
    main()
