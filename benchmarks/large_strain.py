"""Large-strain consolidation of soft columns against `jmpm.analytic.LargeStrainConsolidation`.

    python benchmarks/large_strain.py [--quick] [--ablate] [--out out/large_strain.json]

A 10 m column of soft soil (E = 1000 kPa, nu = 0.25, k = 5e-4 m/s; M = 1200 kPa), ramp (100 s) or
step loads giving final strains of 10%, 20% and 30% (q = M ln(1 / (1 - strain))), on 0.5 m and
0.25 m cells with 1 x 1, 2 x 2 and 3 x 3 points per cell, to t = 2000 s (95% consolidated).
Reported per run: the largest settlement error from the end of the ramp on (relative to the final
settlement), the largest backward step of the settlement between frames (same unit), the largest
pore-pressure error at the sensors (relative to the load), and the failure bits.

`--ablate` repeats the 0.5 m / 2 x 2 runs with each ingredient of the large-deformation treatment
taken out in turn (the paper's linear shape functions; no nodal mass floor; the drained surface
at the cell face instead of where the material is; a constant porosity), to show what each one
does.  The ingredients are switched off by replacing the function the step calls, so the
compiled programs are cleared between variants.
"""

import argparse
import contextlib
import json
import math
import os
import time
import types

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np

import jmpm
import jmpm.integrators.explicit
from jmpm.analysis.analytic import LargeStrainConsolidation
from jmpm.problem.scene import Material, Ramp, Step, SurfaceLoad

jmpm.xla.tune()  # XLA's CPU options for the step (`jmpm.xla`), before the first computation

SOIL = dict(E=1000.0, nu=0.25, k=5e-4)
M = jmpm.laws.kinematics.constrained_modulus(SOIL["E"], SOIL["nu"])


def load_for_strain(strain):
    return M * math.log(1.0 / (1.0 - strain))


def run(strain, ramp, h, ppc, t_end=2000.0, shape_functions="gimp"):
    q = load_for_strain(strain)
    load = Ramp(q, 100.0) if ramp else Step(q)
    scene = jmpm.scenes.seed_column(cell_size=h, points_per_cell=ppc, t_end=t_end, material=Material(**SOIL),
                                    loads=(SurfaceLoad(0.0, h, load),), shape_functions=shape_functions)
    t0 = time.perf_counter()
    r = jmpm.simulate(jmpm.Params(), scene, throw=False)
    wall = time.perf_counter() - t0
    ref = LargeStrainConsolidation.for_scene(scene)
    s, s_ref = np.asarray(r.settlement), ref.settlement(r.times)
    final = ref.final_settlement()
    after = r.times >= (100.0 if ramp else 0.0)
    ys = np.array([y for _, y in scene.sensor_positions])
    p_err = np.abs(np.asarray(r.pore_pressure) - ref.pressure(scene.bodies[0].y1 - ys, r.times))[1:].max() / q
    return dict(strain=strain, load="ramp" if ramp else "step", h=h, ppc=ppc, status=int(r.status),
                settlement_error=float(np.max(np.abs(s - s_ref)[after]) / final),
                backward=float(np.max(np.maximum(-np.diff(s), 0.0)) / final), pressure_error=float(p_err),
                steps=int(r.final.step), wall_s=wall)


@contextlib.contextmanager
def without(ingredient):
    """Take one ingredient of the large-deformation treatment out of the step."""
    saved = {}

    def patch(name, value):
        saved[name] = getattr(jmpm.step, name)
        setattr(jmpm.step, name, value)

    if ingredient == "mass floor":
        orig = jmpm.integrators.explicit.mass_and_momentum_to_nodes
        patch("mass_and_momentum_to_nodes", lambda *a: (lambda m, mv, fl: (m, mv, 0.0 * fl))(*orig(*a)))
    elif ingredient == "drained surface where the material is":
        orig_t = jmpm.integrators.explicit.transmissibilities
        patch("transmissibilities", lambda spec, active, drained, k, offset: orig_t(spec, active, drained, k, None))
    elif ingredient == "porosity update":
        patch("mat", types.SimpleNamespace(**{**vars(jmpm.material), "current_porosity": lambda n0, v0, v: n0 + 0.0 * v}))
    jax.clear_caches()
    try:
        yield
    finally:
        for name, value in saved.items():
            setattr(jmpm.step, name, value)
        jax.clear_caches()


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="0.5 m cells, 2 x 2 points only")
    ap.add_argument("--ablate", action="store_true")
    ap.add_argument("--out", default="out/large_strain.json")
    a = ap.parse_args()
    rows = []
    grid = [(0.5, 2)] if a.quick else [(h, n) for h in (0.5, 0.25) for n in (1, 2, 3)]
    print(f"{'variant':38s} {'strain':>6s} {'load':>5s} {'h':>5s} {'ppc':>3s} {'status':>6s} {'s err':>8s} "
          f"{'backward':>9s} {'p err':>7s}")

    def show(variant, row):
        row["variant"] = variant
        rows.append(row)
        print(f"{variant:38s} {row['strain']:6.2f} {row['load']:>5s} {row['h']:5.2f} {row['ppc']:3d} {row['status']:6d} "
              f"{row['settlement_error']:8.2e} {row['backward']:9.2e} {row['pressure_error']:7.2e}", flush=True)

    for h, n in grid:
        for strain in (0.1, 0.2, 0.3):
            for ramp in (True, False):
                show("default (gimp)", run(strain, ramp, h, n))
    if a.ablate:
        for strain in (0.1, 0.3):
            show("linear shape functions (paper)", run(strain, True, 0.5, 2,
                                                       shape_functions="linear"))
        for ingredient in ("mass floor", "drained surface where the material is", "porosity update"):
            with without(ingredient):
                for strain in (0.1, 0.3):
                    show(f"without {ingredient}", run(strain, True, 0.5, 2))
    os.makedirs(os.path.dirname(a.out) or ".", exist_ok=True)
    with open(a.out, "w") as f:
        json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
