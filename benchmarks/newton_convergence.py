"""Newton's convergence in the implicit mode with the elasto-plastic laws: full Newton on the step's
residual (its coloured AD Jacobian rebuilt at every iterate, no lagging, no line search), relative
residual per iteration.

    python benchmarks/newton_convergence.py [--case prandtl|camclay|both] [--steps-before 8]

prandtl: the smooth strip on weightless Tresca soil (tests/verification/test_footing.py, h = B/4, 16 steps to
s = 0.04 B), the step after --steps-before steps (plastic points under the footing); camclay: the
normally consolidated clay under its fill (tests/verification/test_camclay.py, dt = 5 s), the step after
--steps-before steps.  Quadratic convergence: each residual ~ the square of the one before (the
printed ratio log r_{k+1} / log r_k near 2) until the floor of rounding (~1e-13).
"""

import argparse
import json
import sys
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import jmpm  # noqa: E402
from jmpm.discretisation import discretize  # noqa: E402
from jmpm.integrators import implicit as im  # noqa: E402
from jmpm.integrators.step import initial_state  # noqa: E402

jmpm.xla.tune()  # XLA's CPU options for the step (`jmpm.xla`), before the first computation

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))


def scene_for(case):
    if case == "prandtl":
        from test_footing import strip_on_weightless_soil

        sc = strip_on_weightless_soil(0.25, 0.0)
        return sc.replace(dt=sc.t_end / 16, integrator="implicit", anti_locking="bbar")
    from test_camclay import clay_under_fill

    return clay_under_fill(200.0).replace(dt=5.0, integrator="implicit")


def history(case, steps_before, iterations=8):
    sc = scene_for(case)
    model = discretize(sc, jnp.float64)
    p = jmpm.Params().resolve(sc, jnp.float64)
    state = initial_state(p, model)
    if sc.initial_state == "settled":
        from jmpm.run.geostatic import settle_under_gravity

        state = settle_under_gravity(jmpm.Params(), sc)
    step = jax.jit(lambda s: im.implicit_step(model.integrator, p, model, s))
    for _ in range(steps_before):
        state = step(state)
    setup = jax.jit(lambda s: im._setup(p, model, s))(state)
    seeds, cols, valid = im.model_pattern(model)
    n = seeds.shape[1]
    kind = im._solver_kind(model.integrator, n)
    keep = im.moving_unknowns(model, setup)

    @jax.jit
    def newton_step(x):
        def res(y):
            R, scales, _ = im._residual(p, model, state, setup, y)
            return R, scales

        R, lin, scales = jax.linearize(res, x, has_aux=True)
        fac = im.newton_matrix(im.coloured_products(lin, jnp.asarray(seeds, jnp.float64)), cols, valid, kind)
        return (x - im.newton_solve(fac, cols, R)) * keep, im._rel_residual(model, R, scales)

    x = im._unknowns_guess(model, state, setup) * keep
    rels = []
    for _ in range(iterations):
        x, rel = newton_step(x)
        rels.append(float(rel))
        if rel < 1e-14:
            break
    plastic = float(jnp.mean((state.law["eq_plastic_strain"] > 0).astype(jnp.float64))) if "eq_plastic_strain" in state.law \
        else None
    return dict(case=case, unknowns=n, solver=kind, steps_before=steps_before, relative_residuals=rels,
                log_ratio=[round(float(np.log(b) / np.log(a)), 2) for a, b in zip(rels, rels[1:]) if 0 < a < 1 and b > 0],
                plastic_fraction=plastic)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--case", choices=["prandtl", "camclay", "both"], default="both")
    ap.add_argument("--steps-before", type=int, default=8)
    args = ap.parse_args()
    for case in (["prandtl", "camclay"] if args.case == "both" else [args.case]):
        print(json.dumps(history(case, args.steps_before)), flush=True)


if __name__ == "__main__":
    main()
