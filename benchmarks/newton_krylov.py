"""The implicit step's two Newton iterations side by side: chord steps with the lagged matrix
("direct") and Newton-Krylov ("gmres": GMRES on the exact Jacobian's products, preconditioned by the
lagged matrix; `jmpm.integrators.implicit.krylov_step`).

    python benchmarks/newton_krylov.py [--cells 0.5 0.25 0.125] [--t-end 100] [--prandtl]

strip_footing (elastic, saturated) at dt = 5 s for each cell size, and with ``--prandtl`` the
smooth strip on weightless c-phi 20 soil at h = B/10 in 32 steps (tests/verification/test_footing.py's case).
Each run twice: timed (after compilation: the second call), then counted (the matrix rebuilds, the
lagged matrix's solves and GMRES's Jacobian products per step, by host callbacks that slow it down).
One JSON line per run.
"""

import argparse
import collections
import dataclasses
import json
import os
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)

import jax.scipy.sparse.linalg as jsl  # noqa: E402

import jmpm  # noqa: E402
import jmpm.integrators.implicit as im  # noqa: E402

jmpm.xla.tune()  # XLA's CPU options for the step (`jmpm.xla`), before the first computation

COUNT = collections.Counter()
COUNTING = [False]


def _counted(name, f):
    def g(*args, **kwargs):
        if COUNTING[0]:
            jax.debug.callback(lambda: COUNT.update([name]))
        return f(*args, **kwargs)

    return g


_gmres = jsl.gmres


def _gmres_counted(A, b, **kw):
    return _gmres(_counted("jacobian_products", A), b, **kw)


jsl.gmres = _gmres_counted
im.newton_matrix = _counted("rebuilds", im.newton_matrix)
im.newton_solve = _counted("lagged_solves", im.newton_solve)


def run(label, scene, n_steps):
    out = {}
    for mode in ("direct", "gmres"):
        sc = scene.replace(integrator=dataclasses.replace(scene.integrator, newton=jmpm.Newton(linear=mode)))
        COUNTING[0] = False
        t0 = time.perf_counter()
        r = jmpm.simulate(jmpm.Params(), sc, throw=False)
        t1 = time.perf_counter()
        r = jmpm.simulate(jmpm.Params(), sc, throw=False)
        wall = time.perf_counter() - t1
        COUNT.clear()
        COUNTING[0] = True
        jax.clear_caches()  # retrace with the counters in
        jmpm.simulate(jmpm.Params(), sc, throw=False)
        jax.clear_caches()
        counts = {k: round(v / n_steps, 2) for k, v in COUNT.items()}
        out[mode] = dict(status=int(r.status), newton_per_step=round(float(r.cg_iterations_per_step), 2),
                         first_call_s=round(t1 - t0, 2), wall_s=round(wall, 3), per_step=counts)
    print(json.dumps(dict(case=label, steps=n_steps, **out)), flush=True)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--cells", type=float, nargs="+", default=[0.5, 0.25, 0.125])
    ap.add_argument("--t-end", type=float, default=100.0)
    ap.add_argument("--dt", type=float, default=5.0)
    ap.add_argument("--prandtl", action="store_true")
    a = ap.parse_args()
    for h in a.cells:
        sc = jmpm.scenes.strip_footing(cell_size=h).replace(integrator="implicit", dt=a.dt, t_end=a.t_end)
        run(f"strip_footing h={h}", sc, round(a.t_end / a.dt))
    if a.prandtl:
        sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "tests"))
        from test_footing import strip_on_weightless_soil

        sc = strip_on_weightless_soil(0.1, 20.0)
        sc = sc.replace(dt=sc.t_end / 32, integrator="implicit")
        run("c-phi 20 Prandtl h=B/10", sc, 32)


if __name__ == "__main__":
    main()
