"""Where a step's time goes: a per-operation profile of the compiled time loop.

    python benchmarks/profile_step.py [--scene strip_footing] [--cell-size 0.0625] [--steps 20]
                                      [--mode forward|gradient] [--top 30] [--batch B]

Compiles the scene's run (forward: `jmpm.run.simulate.compile_run`; gradient: `jax.value_and_grad`
of a settlement loss through `jmpm.simulate`), runs it once to warm up, once timed and once under
`jax.profiler.trace`, and reads the trace: the time of every compiled operation (XLA fusion,
scatter, gather, solve) summed over the run.  Prints the wall time per particle-step, then the
`--top` operations by total time with where they come from (the JAX op name: `explicit_step/...`,
`.../while/body` for the pressure solve's CG loop, `transpose(...)` for the backward pass,
`rematted_computation` for the recomputed forward) and the same times grouped by origin.

Times under the profiler are larger than without it (each operation is timed); the shares are what
to read.  An operation that costs far more per element than its arithmetic suggests is usually one
that XLA fused with an expensive producer and recomputes for every element it reads
(`jmpm.kernels.fusion.materialise` is the remedy used in the step).
"""

import argparse
import collections
import glob
import gzip
import json
import re
import tempfile
import time

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp

import jmpm
from jmpm.run.simulate import compile_run

jmpm.xla.tune()  # XLA's CPU options for the step (`jmpm.xla`), before the first computation


def scene_for(a):
    kw = {} if a.cell_size is None else dict(cell_size=a.cell_size)
    base = getattr(jmpm.scenes, a.scene)(dt="auto", **kw)
    t_end = a.steps * base.time_step
    return base.replace(dt=base.time_step, t_end=t_end, output_interval=t_end / 2 if a.mode == "gradient" else t_end)


def origin(op_name: str) -> str:
    phase = "backward " if "transpose(" in op_name else ""
    if "rematted_computation" in op_name:
        phase = "recomputed "
    if "explicit_step/while/body" in op_name or "implicit_step/while/body" in op_name:
        return phase + "pressure CG loop"
    tail = op_name.split("_step/")[-1] if "_step/" in op_name else "outside the step"
    return phase + tail.split("/")[0]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--scene", default="strip_footing")
    ap.add_argument("--cell-size", type=float, default=None)
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--mode", choices=("forward", "gradient"), default="forward")
    ap.add_argument("--top", type=int, default=30)
    ap.add_argument("--batch", type=int, default=0, help="forward: a `jmpm.simulate_batch` of this many members "
                    "(k and E varied as in benchmarks/batch.py); particle-steps count every member's")
    a = ap.parse_args()
    scene = scene_for(a)
    if a.batch:
        import numpy as np

        from jmpm.integrators.step import initial_state
        from jmpm.run.batch import _broadcast, _run_batch

        s = np.linspace(0.0, 1.0, a.batch)
        params = jmpm.Params(k=scene.material.k * 2.0 ** (2 * s - 1), E=scene.material.E * 0.8 ** s[::-1])
        model = jmpm.discretisation.discretize(scene, jnp.float64)
        p = jax.vmap(lambda q: q.resolve(scene, jnp.float64))(_broadcast(params, a.batch))
        state0 = jax.vmap(initial_state, in_axes=(0, None))(p, model)
        compiled = _run_batch.lower(p, model, state0).compile()
        n_p = a.batch * int(model.x0_p.shape[0])
        hlo = compiled.as_text()

        def call():
            return jax.block_until_ready(compiled(p, model, state0))
    elif a.mode == "forward":
        run = compile_run(scene)
        n_p = int(run.model.x0_p.shape[0])
        hlo = run._compiled.as_text()
        call = run
    else:
        def loss(x):
            r = jmpm.simulate(jmpm.Params(k=jnp.exp(x[0]), E=jnp.exp(x[1])), scene)
            return jnp.sum(r.settlement ** 2)

        f = jax.jit(jax.value_and_grad(loss))
        x = jnp.log(jnp.array([scene.material.k, scene.material.E]))
        hlo = f.lower(x).compile().as_text()
        n_p = int(jmpm.discretisation.discretize(scene, jnp.float64).x0_p.shape[0])

        def call():
            return jax.block_until_ready(f(x))
    call()
    t0 = time.perf_counter()
    call()
    wall = time.perf_counter() - t0
    meta = {m.group(1): m.group(2) for m in re.finditer(r"%([\w.\-]+) = [^\n]*?op_name=\"([^\"]*)\"", hlo)}
    shape = {m.group(1): m.group(2) for m in re.finditer(r"%([\w.\-]+) = (\S+)", hlo)}
    trace_dir = tempfile.mkdtemp(prefix="jmpm_profile_")
    with jax.profiler.trace(trace_dir):
        call()
    events = json.load(gzip.open(glob.glob(trace_dir + "/**/*.trace.json.gz", recursive=True)[0]))["traceEvents"]
    total, count = collections.Counter(), collections.Counter()
    for e in events:
        name = e.get("name", "")
        if e.get("ph") == "X" and name in meta and not name.startswith(("while", "cond")):
            total[name] += e["dur"]
            count[name] += 1
    per = 1e3 / (a.steps * n_p)  # us -> ns per particle-step
    other = collections.Counter()
    for e in events:
        if e.get("ph") == "X" and e.get("name", "") not in meta:
            other[e.get("name", "")] += e["dur"]
    print("unattributed (not an operation of the compiled program):",
          ", ".join(f"{n} {per * v:.0f}" for n, v in other.most_common(8)))
    print(json.dumps(dict(scene=a.scene, mode=a.mode, particles=n_p, steps=a.steps,
                          ns_per_particle_step=round(1e9 * wall / (a.steps * n_p), 1),
                          profiled_ns_per_particle_step=round(per * sum(total.values()), 1))))
    print(f"\n{'ns/p-step':>10} {'calls':>7}  operation / output shape / origin")
    for name, v in total.most_common(a.top):
        print(f"{per * v:10.1f} {count[name]:7d}  {name[:34]:34s} {shape.get(name, '')[:36]:36s} {origin(meta[name])}")
    groups = collections.Counter()
    for name, v in total.items():
        groups[origin(meta[name])] += v
    print(f"\n{'ns/p-step':>10}  origin")
    for g, v in groups.most_common(a.top):
        print(f"{per * v:10.1f}  {g}")


if __name__ == "__main__":
    main()
