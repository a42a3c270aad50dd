"""Batch speed-up: `jmpm.simulate_batch` of B parameter sets against B single `jmpm.simulate`
calls, on seed_column (paper parameters, 0.5 m cells, the auto dt), both after compilation, in one
process.  The members differ in k and E (k from 0.5x to 2x, E from 0.8x to 1x the paper's: the auto dt stays stable).

    python benchmarks/batch.py [--sizes 1,4,16,32,64,256] [--t-end 200] [--singles 8]

The single-call time is the mean of `--singles` calls (of one compiled program) times B.
Prints one JSON line per batch size: wall of the batch, wall of B singles, the speed-up, and the
largest difference of a member's settlement from its single run (checked on the first `--singles`).
"""

import argparse
import json
import time

import jax
import numpy as np

import jmpm

jmpm.xla.tune()  # XLA's CPU options for the step (`jmpm.xla`), before the first computation


def members(n):
    s = np.linspace(0.0, 1.0, n)
    return jmpm.Params(k=5.52e-5 * 2.0 ** (2 * s - 1), E=4350.0 * 0.8 ** s[::-1])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="1,4,16,32,64,256")
    ap.add_argument("--t-end", type=float, default=200.0)
    ap.add_argument("--singles", type=int, default=8)
    ap.add_argument("--scene", default="seed_column")
    a = ap.parse_args()
    scene = getattr(jmpm.scenes, a.scene)(t_end=a.t_end)

    def single(p):  # a plain call, as a user makes it (concrete values: the unrolled loop)
        return jmpm.simulate(p, scene).settlements

    for n in (int(x) for x in a.sizes.split(",")):
        params = members(n)
        m = min(n, a.singles)
        jax.block_until_ready(single(jmpm.run.batch.member(params, 0)))  # compile
        t0 = time.perf_counter()
        refs = [jax.block_until_ready(single(jmpm.run.batch.member(params, i))) for i in range(m)]
        t_single = (time.perf_counter() - t0) / m
        jmpm.simulate_batch(params, scene)  # compile
        t0 = time.perf_counter()
        r = jmpm.simulate_batch(params, scene)
        jax.block_until_ready(r.settlements)
        t_batch = time.perf_counter() - t0
        diff = max(float(np.max(np.abs(np.asarray(r.settlements[i]) - np.asarray(refs[i])))) for i in range(m))
        print(json.dumps(dict(scene=a.scene, batch=n, devices=len(jax.devices()), batch_s=t_batch,
                              singles_s=n * t_single, speedup=n * t_single / t_batch, max_diff_m=diff)), flush=True)


if __name__ == "__main__":
    main()
