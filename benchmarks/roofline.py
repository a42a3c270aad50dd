"""What bounds a step's time on this machine: the memory traffic or the kernel launches.

    python benchmarks/roofline.py [--scene strip_footing] [--cells 0.5,0.25,0.1] [--dtype float64]

Measures, in one process:

* bandwidth: a fused ``x <- a x + y`` repeated in a compiled loop over arrays of 1, 16 and 256 MiB
  (two reads and one write per element, buffers reused): GB/s as XLA's CPU code reaches it, from
  the caches (1 MiB) to main memory (256 MiB);
* launch: a compiled loop whose body is a chain of small dependent kernels (each a reduction and
  an update of 80 values, the size of seed_column's point arrays): us per kernel, counted in the
  compiled program;
* per scene size (``--scene``, refined with ``--cells``, 2 x 2 points per cell, the auto dt): the
  explicit step's bytes accessed and flops per particle-step (XLA's cost analysis of one compiled
  step; a loop body counted once, i.e. one pressure-solve iteration), its kernels (the compiled
  step's top-level operations and those of the pressure solve's loop body), the CG iterations per
  step, and the measured ns per particle-step (the compiled time loop over ~2 million
  particle-steps in two frames or more of at most 1000 steps, the best of two runs).

Prints one JSON line per measurement.  The two floors per size: ``bytes / bandwidth`` (the memory
floor, at the 16 MiB and the 256 MiB bandwidth) and ``kernels x launch / points`` (the launch
floor).  A step whose measured time is near its memory floor is bounded by its traffic: only
fewer bytes per point (fewer values kept between kernels, float32) make it faster on this CPU.
"""

import argparse
import json
import re
import time

import jax
import jax.numpy as jnp

import jmpm
from jmpm.discretisation import discretize
from jmpm.integrators.step import initial_state, step

jmpm.xla.tune()  # XLA's CPU options for the step (`jmpm.xla`), before the first computation


def _best(fn, *args, repeat=5):
    jax.block_until_ready(fn(*args))
    walls = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        walls.append(time.perf_counter() - t0)
    return min(walls)


def bandwidth(mib: float, dtype, sweeps: int = 20) -> float:
    """GB/s of ``x <- a x + y`` (3 x the array's bytes per sweep) over arrays of `mib` MiB."""
    n = int(mib * 2**20 / jnp.dtype(dtype).itemsize)
    x, y = jnp.ones(n, dtype), jnp.full(n, 1e-3, dtype)
    run = jax.jit(lambda x, y: jax.lax.fori_loop(0, sweeps, lambda _, x: 0.999 * x + y, x))
    return 3 * n * jnp.dtype(dtype).itemsize * sweeps / _best(run, x, y) / 1e9


def _ops_per_computation(hlo_text: str) -> dict[str, int]:
    """Operations (kernels) of each computation of compiled HLO text, parameters, constants, tuples
    and bitcasts left out (they launch nothing)."""
    ops, cur = {}, None
    for line in hlo_text.splitlines():
        head = re.match(r"^(ENTRY )?%?([\w.\-]+) .*\{$", line)
        if head and not line.startswith(" "):
            cur = head.group(2)
            ops[cur] = 0
        elif cur and line.startswith("  "):
            m = re.match(r"\s+(ROOT )?%?[\w.\-]+ = .*? ([a-z][\w\-]*)\(", line)
            if m and m.group(2) not in ("parameter", "constant", "get-tuple-element", "tuple", "bitcast"):
                ops[cur] += 1
    return ops


def _while_bodies(hlo_text: str) -> list[str]:
    return re.findall(r" while\(.*?body=%?([\w.\-]+)", hlo_text)


def launch(points: int = 80, chain: int = 40, steps: int = 2000, dtype=jnp.float64) -> tuple[float, int]:
    """us per kernel of a loop body that is a chain of small dependent kernels, and the body's kernel count."""
    def body(_, x):
        for _ in range(chain):
            x = 0.999 * x + 1e-6 * jnp.sum(x)  # the sum needs all of x: a kernel boundary each time
        return x

    run = jax.jit(lambda x: jax.lax.fori_loop(0, steps, body, x))
    x = jnp.ones(points, dtype)
    text = run.lower(x).compile().as_text()
    ops = _ops_per_computation(text)
    kernels = max(ops[b] for b in _while_bodies(text))
    return _best(run, x, repeat=3) / (steps * kernels) * 1e6, kernels


def scene_costs(name: str, h: float, dtype) -> dict:
    base = getattr(jmpm.scenes, name)(cell_size=h, dt="auto")
    model = discretize(base, jnp.dtype(dtype))
    n_p = int(model.x0_p.shape[0])
    params = jmpm.Params().resolve(base, model.x0_p.dtype)
    compiled = jax.jit(lambda p, s: step(p, model, s)).lower(params, initial_state(params, model)).compile()
    cost = compiled.cost_analysis()
    cost = cost[0] if isinstance(cost, list) else cost
    text = compiled.as_text()
    ops = _ops_per_computation(text)
    entry = [c for c in ops if re.search(rf"^ENTRY %?{re.escape(c)} ", text, re.M)]
    bodies = _while_bodies(text)
    n = max(5, int(2e6 / n_p))  # ~2 million particle-steps: long enough that a call's overhead does not count
    # two frames or more, of at most 1000 steps: a time loop of small kernels run as one frame (the
    # loop at the program's top level) is executed over both cores and runs ~1.6x slower on a CPU
    frames = max(2, n // 1000)
    n = frames * (n // frames)
    scene = base.replace(dt=base.time_step, t_end=n * base.time_step, output_interval=n // frames * base.time_step)
    jmpm.simulate(jmpm.Params(), scene, dtype=dtype)  # compile
    walls = []
    for _ in range(2):
        t0 = time.perf_counter()
        r = jmpm.simulate(jmpm.Params(), scene, dtype=dtype)
        jax.block_until_ready(r.settlements)
        walls.append(time.perf_counter() - t0)
    return dict(scene=name, cell_size=h, points=n_p, cells=int(model.spec.n_cells), dtype=str(dtype),
                bytes_per_particle_step=round(cost["bytes accessed"] / n_p),
                flops_per_particle_step=round(cost["flops"] / n_p),
                step_kernels=ops[entry[0]] if entry else None, cg_body_kernels=max((ops[b] for b in bodies), default=0),
                cg_per_step=round(r.cg_iterations_per_step, 1),
                ns_per_particle_step=round(1e9 * min(walls) / (n * n_p)))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--scene", default="strip_footing")
    ap.add_argument("--cells", default="0.5,0.25,0.1")
    ap.add_argument("--dtype", default="float64")
    a = ap.parse_args()
    dtype = jnp.dtype(a.dtype)
    bw = {mib: bandwidth(mib, dtype) for mib in (1, 16, 256)}
    print(json.dumps(dict(measure="bandwidth", dtype=a.dtype, GB_per_s={f"{k} MiB": round(v, 1) for k, v in bw.items()})))
    us, k = launch(dtype=dtype)
    print(json.dumps(dict(measure="launch", us_per_kernel=round(us, 3), kernels_in_body=k)))
    for h in (float(c) for c in a.cells.split(",")):
        c = scene_costs(a.scene, h, dtype)
        # the memory floor from the caches' bandwidth (16 MiB) to main memory's (256 MiB)
        c["memory_floor_ns"] = [round(c["bytes_per_particle_step"] / bw[mib], 1) for mib in (16, 256)]
        c["launch_floor_ns"] = round(1e3 * us * (c["step_kernels"] + c["cg_per_step"] * c["cg_body_kernels"]) / c["points"], 1)
        print(json.dumps(dict(measure="step", **c)), flush=True)


if __name__ == "__main__":
    main()
