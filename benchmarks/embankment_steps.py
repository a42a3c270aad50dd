"""The implicit step of a settling embankment, step by step: what makes a step expensive.

    python benchmarks/embankment_steps.py [--cells 0.25] [--steps 73] [--kept 8] [--every 1]

examples/embankment_years.toml (two stages, two years, SuperLU chord steps) with its grid refined to
--cells m, run one compiled step at a time.  Per step one line: its wall time, the rows of the Newton
system whose kind changed from the structure the lagged matrix was built for (a node held or
following its neighbours, a cell solved or not: `jmpm.integrators.implicit._structure`), the nodes
in `thin_nodes`'s band (5-10% fill; Newton's direction is damped on those among them whose row
changed), the SuperLU factorisations made and the Newton iterations taken; at the end one JSON line
with the totals and the largest settlement.  --kept sets `jmpm.integrators.implicit.STRUCTURE_KEPT`
(the changed rows up to which the lagged factors are kept and corrected, `row_update`; 0: rebuilt
at any change).  Run two settings side by side (two processes) to compare them: timings on a
shared machine are noisy.
"""

import argparse
import json
import pathlib
import time

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402

import jmpm  # noqa: E402
from jmpm.discretisation import discretize  # noqa: E402
from jmpm.integrators import implicit as im  # noqa: E402
from jmpm.integrators.step import initial_state  # noqa: E402

jmpm.xla.tune()

EXAMPLE = pathlib.Path(__file__).resolve().parents[1] / "examples" / "embankment_years.toml"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--cells", type=float, default=0.25, help="cell size [m] (the example's: 1.0)")
    ap.add_argument("--steps", type=int, default=73, help="steps to run (the example's two years: 73)")
    ap.add_argument("--kept", type=int, default=im.STRUCTURE_KEPT)
    ap.add_argument("--every", type=int, default=1, help="print every EVERY-th step")
    a = ap.parse_args()
    im.STRUCTURE_KEPT = a.kept
    h = a.cells
    scene = jmpm.load_scene(EXAMPLE)
    scene = scene.replace(grid=jmpm.Grid(cell_size=h, shape=(round(30 / h), round(10 / h) + 1)))
    model = discretize(scene)
    params = jmpm.Params().resolve(scene, jnp.float64)
    step = jax.jit(lambda s: im.implicit_step(model.integrator, params, model, s))
    damped = jax.jit(lambda s: jnp.sum(im._setup(params, model, s)["damp"] > 0))
    s = jax.jit(lambda: initial_state(params, model))()
    t_all = time.perf_counter()
    after_first, factorisations, newton = 0.0, 0, 0
    for i in range(a.steps):
        n_damped = int(damped(s))
        issued = im._FACTORS.issued
        t0 = time.perf_counter()
        s_next = jax.block_until_ready(step(s))
        dt = time.perf_counter() - t0
        changed = int(jnp.sum(s_next.newton["structure"] != s.newton["structure"]))
        made, its = im._FACTORS.issued - issued, int(s_next.cg_iterations - s.cg_iterations)
        factorisations, newton = factorisations + made, newton + its
        after_first += dt if i else 0.0
        if i % a.every == 0:
            print(f"step {i:4d} {1e3 * dt:9.1f} ms  rows changed {changed:6d}  in the band {n_damped:5d}  "
                  f"factorisations {made}  newton {its:3d}  status {int(s_next.status)}", flush=True)
        s = s_next
    print(json.dumps(dict(cells=h, kept=a.kept, unknowns=int(s.newton["du"].shape[0] + s.p_E.shape[0]), steps=a.steps,
                          factorisations=factorisations, newton=newton, s_after_first_step=round(after_first, 1),
                          s_in_all=round(time.perf_counter() - t_all, 1), status=int(s.status),
                          largest_settlement=float(jnp.max(-s.u_t[:, 1])))), flush=True)


if __name__ == "__main__":
    main()
