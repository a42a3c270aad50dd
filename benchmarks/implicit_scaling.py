"""The implicit step's linear algebra as the problem grows: the JAX-only iterative path
(``GMRES(preconditioner=Multigrid())``: block multigrid, `jmpm.solvers.stencil`) against the SuperLU
path (``GMRES()``: the lagged matrix factorised on the host), in one process.

    python benchmarks/implicit_scaling.py [--cells 1.0 0.5 0.25] [--laws elastic mohr_coulomb] [--steps 10] [--skip 0]
        [--paths default superlu multigrid multigrid-previous] [--no-split]
    python benchmarks/implicit_scaling.py --cells 1.0 0.25 --variants ["cheb2 block W" ...]

strip_footing (examples/strip_footing.toml's scene) refined, implicit, dt = 10 s.  Per cell size, law and
path one JSON line: unknowns, the run's wall time per step (after compilation: the second call), Newton
iterations per step, GMRES iterations per Newton step (the iterative path's count), the time per Newton
iteration per unknown [us], and the split at the first step's start: the coloured assembly (jvps), the
preconditioner's setup (multigrid hierarchy, or the SuperLU factorisation), one Newton step's linear
solve (GMRES to 1e-2 on the exact products with the preconditioner, or the lagged factors' solve);
peak_rss_mb is the process's peak resident memory so far (it only grows from row to row: run one
row per process to read a row's own).  With ``--skip K`` the per-step figures are those of the steps
after the first K (a run of K steps subtracted from one of K + steps), which leaves out the early
steps' rebuilds of the Newton matrix (the footing's contact forming).  ``default`` is the scene's own
choice (`jmpm.Newton`'s "auto": the chord iteration on SuperLU factors for elastic soil);
``multigrid-aggregation`` runs the displacement cycle by aggregation (rigid-body modes, Chebyshev), and
``multigrid-previous`` that with l1-Jacobi; ``--variants`` compares the displacement cycles of `VARIANTS` at the first step instead
(`variants`).
"""

import argparse
import contextlib
import dataclasses
import functools
import json
import resource
import time

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import jmpm  # noqa: E402
from jmpm.discretisation import discretize  # noqa: E402
from jmpm.integrators import implicit as im  # noqa: E402
from jmpm.integrators.step import initial_state  # noqa: E402
from jmpm.solvers import krylov, stencil  # noqa: E402

jmpm.xla.tune()

PATHS = {"default": "auto", "superlu": jmpm.GMRES(), "multigrid": jmpm.GMRES(preconditioner=jmpm.Multigrid()),
         "multigrid-aggregation": jmpm.GMRES(preconditioner=jmpm.Multigrid()),
         "multigrid-previous": jmpm.GMRES(preconditioner=jmpm.Multigrid())}
# the displacement cycle of a path where it is not `jmpm.solvers.multigrid.build_aggregation`'s default
# (set for that run by wrapping `stencil.build_saddle`, the compilation caches cleared around it)
PATH_CYCLES = {"multigrid-aggregation": dict(transfer="aggregation"),
               "multigrid-previous": dict(transfer="aggregation", smoother="jacobi", scaling="l1")}


def _scene(h, law, steps, linear):
    sc = jmpm.scenes.strip_footing(cell_size=h).replace(integrator="implicit", dt=10.0, t_end=10.0 * steps)
    if law == "mohr_coulomb":
        sc = sc.replace(material=jmpm.MohrCoulomb(E=4350.0, nu=0.3, rho=1.5, cohesion=10.0, friction_angle=20.0,
                                                  dilation_angle=0.0, k=5.52e-5))
    return sc.replace(integrator=dataclasses.replace(sc.integrator, newton=jmpm.Newton(linear=linear)))


def _best(f, *args, repeat=3):
    jax.block_until_ready(f(*args))
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        jax.block_until_ready(f(*args))
        ts.append(time.perf_counter() - t0)
    return min(ts)


def split(scene, path):
    """(assembly, setup, one linear solve) [s] at the first step's start."""
    model = discretize(scene)
    params = jmpm.Params().resolve(scene, jnp.float64)
    state = initial_state(params, model)
    newton = im._Newton.of(model.integrator, model, jnp.float64)
    seeds = jnp.asarray(newton.seeds, jnp.float64)

    @jax.jit
    def prepare(state):
        setup = im._setup(params, model, state)
        keep = im.moving_unknowns(model, setup)
        return setup, keep, im._structure(model.spec, setup), im._unknowns_guess(model, state, setup) * keep

    setup, keep, structure, x = prepare(state)

    def res(y):
        return im._residual(params, model, state, setup, y)[0]

    assemble = jax.jit(lambda y: im.coloured_products(jax.linearize(res, y)[1], seeds))
    vals = assemble(x)
    t_assembly = _best(assemble, x)
    R = res(x)
    if path.startswith("multigrid"):
        build = jax.jit(lambda v: im._multigrid_matrix(model, v, keep, structure))
        t_setup = _best(build, vals)
        fac = build(vals)

        @jax.jit
        def solve(R):
            _, lin = jax.linearize(res, x)
            return krylov.gmres(lambda v: keep * lin(keep * v) + (1 - keep) * v, R * keep,
                                lambda r: im.solve_newton(fac, newton.cols, r), weight=fac["w"], rtol=1e-2,
                                restart=20, max_cycles=2)[0]
    else:
        vals_np = np.asarray(jnp.where(newton.valid, vals, 0.0))
        t0 = time.perf_counter()
        lu = im._HostFactors._lu(vals_np, newton.cols)
        t_setup = time.perf_counter() - t0
        R_np = np.asarray(R)

        def solve(R):
            return lu.solve(R_np)
    return t_assembly, t_setup, _best(solve, R)


# the displacement cycle's variants (`jmpm.solvers.multigrid.build_aggregation`; "default": its defaults)
VARIANTS = {
    "geometric cheb2 block W (default)": dict(),
    "geometric cheb2 block V": dict(cycle_kind="V"),
    "l1-jacobi W (previous)": dict(transfer="aggregation", smoother="jacobi", scaling="l1"),
    "l1-jacobi V": dict(transfer="aggregation", smoother="jacobi", scaling="l1", cycle_kind="V"),
    "block-jacobi W": dict(transfer="aggregation", smoother="jacobi", scaling="block"),
    "cheb2 l1 W": dict(transfer="aggregation", smoother="chebyshev", scaling="l1", degree=2),
    "cheb2 block W": dict(transfer="aggregation", smoother="chebyshev", scaling="block", degree=2),
    "cheb3 block W": dict(transfer="aggregation", smoother="chebyshev", scaling="block", degree=3),
    "cheb2 block V": dict(transfer="aggregation", smoother="chebyshev", scaling="block", degree=2, cycle_kind="V"),
    "cheb3 block V": dict(transfer="aggregation", smoother="chebyshev", scaling="block", degree=3, cycle_kind="V"),
    "SA cheb2 block W": dict(transfer="aggregation", smoother="chebyshev", scaling="block", degree=2, smoothed=1),
    "SA cheb2 block V": dict(transfer="aggregation", smoother="chebyshev", scaling="block", degree=2, smoothed=1, cycle_kind="V"),
    "cheb2 block W coarse 200": dict(transfer="aggregation", smoother="chebyshev", scaling="block", degree=2, dense_max=200),
}


def variants(h, names, repeat=3):
    """Per displacement-cycle variant at the first step's start of strip_footing (elastic, cell h):
    the preconditioner's setup, one application, one exact Jacobian product, and GMRES to 1e-2 and
    1e-6 (restart 40) on the exact products: iterations and time per iteration.  One JSON line each."""
    sc = _scene(h, "elastic", 1, PATHS["multigrid"])
    model = discretize(sc)
    params = jmpm.Params().resolve(sc, jnp.float64)
    state = initial_state(params, model)
    _, cols, valid = im.model_pattern(model)
    seeds = jnp.asarray(im.model_pattern(model)[0], jnp.float64)
    spec = model.spec

    @jax.jit
    def prepare(state):
        setup = im._setup(params, model, state)
        keep = im.moving_unknowns(model, setup)
        return setup, keep, im._structure(spec, setup), im._unknowns_guess(model, state, setup) * keep

    setup, keep, structure, x = prepare(state)

    def res(y):
        return im._residual(params, model, state, setup, y)[0]

    assemble = jax.jit(lambda y: jnp.where(valid, im.coloured_products(jax.linearize(res, y)[1], seeds), 0.0))
    vals = assemble(x)
    t_assembly = _best(assemble, x, repeat=repeat)
    R = res(x) * keep
    index = stencil.layout(cols, valid, spec.nx, spec.ny, im._pattern_reach(model), True)
    n2 = 2 * spec.n_nodes
    keep_u, solved = keep[:n2], structure[4 * spec.n_nodes:].reshape(spec.ny, spec.nx)
    row_max = jnp.max(jnp.abs(vals), axis=0)
    w = 1.0 / jnp.where(row_max > 0, row_max, 1.0)
    product = jax.jit(lambda v: keep * jax.linearize(res, x)[1](keep * v) + (1 - keep) * v)
    t_product = _best(product, R, repeat=repeat)
    print(json.dumps(dict(h=h, unknowns=int(x.shape[0]), assembly_ms=round(1e3 * t_assembly, 1),
                          exact_product_ms=round(1e3 * t_product, 2))), flush=True)
    for name in names:
        opts = dict(VARIANTS[name])
        dense_max, cycle_kind = opts.pop("dense_max", 48), opts.pop("cycle_kind", "W")
        build = jax.jit(lambda v, o=opts, d=dense_max, c=cycle_kind: stencil.build_saddle(
            v, index, keep_u, solved, spec.nx, spec.ny, d, c, 1, **o))
        t0 = time.perf_counter()
        P = jax.block_until_ready(build(vals))
        t_compile = time.perf_counter() - t0
        t_setup = _best(build, vals, repeat=repeat)
        apply = jax.jit(lambda P, r: stencil.apply_saddle(P, r))
        t_apply = _best(apply, P, R, repeat=repeat)
        out = dict(h=h, variant=name, levels=P.u.n_levels, build_first_s=round(t_compile, 1),
                   setup_ms=round(1e3 * t_setup, 1), apply_ms=round(1e3 * t_apply, 2))
        for tol in (1e-2, 1e-6):
            solve = jax.jit(lambda P, R, tol=tol: krylov.gmres(product, R, lambda r: stencil.apply_saddle(P, r),
                                                               weight=w, rtol=tol, restart=40, max_cycles=5))
            _, its, rel = solve(P, R)
            t = _best(solve, P, R, repeat=repeat)
            out[f"its_{tol:g}"] = int(its)
            out[f"ms_per_it_{tol:g}"] = round(1e3 * t / max(int(its), 1), 2)
        print(json.dumps(out), flush=True)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--cells", type=float, nargs="+", default=[1.0, 0.5, 0.25])
    ap.add_argument("--laws", nargs="+", default=["elastic", "mohr_coulomb"])
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--skip", type=int, default=0, help="time the steps after the first SKIP (a run of SKIP steps "
                    "subtracted): the run's early steps rebuild the Newton matrix while the footing's contact forms")
    ap.add_argument("--no-split", action="store_true")
    ap.add_argument("--paths", nargs="+", default=["superlu", "multigrid"], choices=list(PATHS))
    ap.add_argument("--variants", nargs="*", help="the displacement cycle's variants at the first step (VARIANTS; "
                    "none named: all) instead of the runs")
    a = ap.parse_args()
    if a.variants is not None:
        for h in a.cells:
            variants(h, a.variants or list(VARIANTS))
        return
    for h in a.cells:
        for law in a.laws:
            settled = None
            for name in a.paths:
                with _cycle_of(name):
                    runs = {k: _timed(_scene(h, law, k, PATHS[name])) for k in sorted({a.skip, a.skip + a.steps} - {0})}
                r, wall, first = runs[a.skip + a.steps]
                newton_total = float(r.cg_iterations_per_step) * (a.skip + a.steps)
                krylov_total = int(r.final.newton.get("krylov", 0))
                if a.skip:  # the steps after the first `skip` alone: the difference of the two runs
                    r0, wall0, _ = runs[a.skip]
                    wall -= wall0
                    newton_total -= float(r0.cg_iterations_per_step) * a.skip
                    krylov_total -= int(r0.final.newton.get("krylov", 0))
                sc = _scene(h, law, a.steps, PATHS[name])
                n = int(r.final.newton["du"].shape[0] + r.final.p_E.shape[0])
                newton = newton_total / a.steps
                out = dict(h=h, law=law, path=name, unknowns=n, status=int(r.status), first_call_s=round(first, 1),
                           skipped_steps=a.skip, step_ms=round(1e3 * wall / a.steps, 1), newton_per_step=round(newton, 2),
                           us_per_newton_per_unknown=round(1e6 * wall / (a.steps * newton) / n, 3),
                           settlement=float(r.settlements[-1, 0]))
                if "krylov" in r.final.newton:
                    out["gmres_per_newton"] = round(krylov_total / newton_total, 2)
                if not a.no_split:
                    with _cycle_of(name):
                        ta, ts, tk = split(sc, name)
                    out.update(assembly_ms=round(1e3 * ta, 1), setup_ms=round(1e3 * ts, 1), solve_ms=round(1e3 * tk, 1))
                if settled is None:
                    settled = out["settlement"]
                out.update(settlement_vs_first_path=out["settlement"] / settled - 1,
                           peak_rss_mb=round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024))
                print(json.dumps(out), flush=True)


def _timed(scene):
    """(the run's result, its wall time on the second call [s], the first call's (compilation and run) [s])."""
    t0 = time.perf_counter()
    jax.block_until_ready(jmpm.simulate(jmpm.Params(), scene, throw=False).settlements)
    t1 = time.perf_counter()
    r = jmpm.simulate(jmpm.Params(), scene, throw=False)
    jax.block_until_ready(r.settlements)
    return r, time.perf_counter() - t1, t1 - t0


@contextlib.contextmanager
def _cycle_of(path):
    """The displacement cycle of `path` (`PATH_CYCLES`) for the runs inside."""
    if path not in PATH_CYCLES:
        yield
        return
    original = stencil.build_saddle
    stencil.build_saddle = functools.partial(original, **PATH_CYCLES[path])
    jax.clear_caches()
    try:
        yield
    finally:
        stencil.build_saddle = original
        jax.clear_caches()


if __name__ == "__main__":
    main()
