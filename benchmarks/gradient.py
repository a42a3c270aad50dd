"""Gradient cost: wall time of jax.value_and_grad over wall time of the forward run (both
`jax.jit`-compiled, after compilation), and peak memory of each, on seed_column (paper parameters,
0.5 m cells, dt = 0.008 s ~ the largest stable, t_end = 3000 s) or another built-in scene
(`--scene strip_footing`, `--scene levee`: their default cells, dt = "auto" unless --dt).  Each mode
runs in its own process so that peak RSS is its own; a third process runs both in turn, `--repeat`
times each, and reports the ratio of their minima (the figure to quote: this CPU is shared, and a
busy second core slows the forward, which uses it, more than the gradient).

    python benchmarks/gradient.py [--scene seed_column] [--t-end 3000] [--dt 0.008] [--implicit]

--memory-only: compile the gradient program and print its buffers (`memory_analysis`), without
running it: `--t-end 8000` is 10^6 steps of seed_column.
--implicit: the implicit mode (`jmpm.implicit`, gradients by the implicit function theorem), e.g.
--implicit --dt 25 (120 steps).
"""

import argparse
import json
import subprocess
import sys

CHILD = r"""
import json, resource, sys, time
import jax
jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp
import jmpm
jmpm.xla.tune()
mode, t_end, dt, integ, name = sys.argv[1], float(sys.argv[2]), sys.argv[3], sys.argv[4], sys.argv[5]
dt = "auto" if dt == "auto" else float(dt)
out = max(10.0, dt) if dt != "auto" else 10.0
scene = getattr(jmpm.scenes, name)(dt=dt, t_end=t_end, output_interval=min(out, t_end), integrator=integ)
def loss(x):
    r = jmpm.simulate(jmpm.Params(k=jnp.exp(x[0]), E=jnp.exp(x[1])), scene)
    return jnp.sum(r.settlement ** 2) + 1e-4 * jnp.sum(r.pore_pressure ** 2)
f = jax.jit(loss) if mode in ("forward", "alternate") else jax.jit(jax.value_and_grad(loss))
x = jnp.log(jnp.array([scene.material.k, scene.material.E]))
if mode == "memory":  # the compiled gradient's buffers (XLA's buffer assignment), without running it
    m = f.lower(x).compile().memory_analysis()
    print(json.dumps(dict(mode=mode, scene=name, steps=scene.n_steps, frames=scene.n_intervals,
                          temp_MiB=m.temp_size_in_bytes / 2**20)))
    sys.exit(0)
if mode == "alternate":  # forward and gradient in turn, `repeat` times each: the minima's ratio
    g = jax.jit(jax.value_and_grad(loss))
    jax.block_until_ready(f(x)); jax.block_until_ready(g(x))
    walls = {"forward": [], "gradient": []}
    for _ in range(int(sys.argv[6])):
        for label, fn in (("forward", f), ("gradient", g)):
            t0 = time.perf_counter(); jax.block_until_ready(fn(x)); walls[label].append(time.perf_counter() - t0)
    print(json.dumps(dict(mode=mode, scene=name, steps=scene.n_steps_taken, forward_s=walls["forward"],
                          gradient_s=walls["gradient"], ratio_of_minima=min(walls["gradient"]) / min(walls["forward"]))))
    sys.exit(0)
t0 = time.perf_counter(); jax.block_until_ready(f(x)); first = time.perf_counter() - t0
t0 = time.perf_counter(); out = jax.block_until_ready(f(x)); wall = time.perf_counter() - t0
print(json.dumps(dict(mode=mode, scene=name, steps=scene.n_steps_taken, wall_s=wall, first_call_s=first,
                      peak_rss_MiB=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)))
"""


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--t-end", type=float, default=3000.0)
    ap.add_argument("--dt", default=None, help="time step [s] (default 0.008 on seed_column, else auto)")
    ap.add_argument("--scene", default="seed_column")
    ap.add_argument("--implicit", action="store_true")
    ap.add_argument("--repeat", type=int, default=3,
                    help="runs of each in the third process, forward and gradient in turn (the minima's ratio)")
    ap.add_argument("--memory-only", action="store_true",
                    help="compile the gradient only and print its buffer size (e.g. --t-end 8000: 10^6 steps)")
    a = ap.parse_args()
    res = {}
    for mode in (("memory",) if a.memory_only else ("forward", "gradient", "alternate")):
        dt = a.dt or ("0.008" if a.scene == "seed_column" else "auto")
        out = subprocess.run([sys.executable, "-c", CHILD, mode, str(a.t_end), dt,
                              "implicit" if a.implicit else "explicit", a.scene, str(a.repeat)], capture_output=True,
                             text=True, check=True)
        res[mode] = json.loads(out.stdout.strip().splitlines()[-1])
    if not a.memory_only:  # the single runs' ratio (noisy: a busy second core slows the forward most)
        res["ratio_gradient_over_forward"] = res["gradient"]["wall_s"] / res["forward"]["wall_s"]
    print(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
