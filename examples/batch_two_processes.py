"""Launch recipe: one `jmpm.simulate_batch` split over the devices of several processes (hosts).

Every process runs this same script with its own process id; `jax.distributed.initialize` must come
before anything touches JAX's devices.  On one machine, for a try-out (two processes, two simulated
CPU devices each, four devices in all):

    for i in 0 1; do
      XLA_FLAGS=--xla_force_host_platform_device_count=2 \\
        python examples/batch_two_processes.py --process-id $i --num-processes 2 &
    done; wait

On a cluster, give every host the coordinator's address (host:port of process 0) and its own id,
e.g. from the scheduler (SLURM: jax.distributed.initialize() with no arguments reads it).
Each process passes the same full batch; the result's arrays are global `jax.Array`s, of which a
process reads the shards on its own devices (`addressable_shards`).
"""

import argparse

import jax


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--process-id", type=int, required=True)
    ap.add_argument("--num-processes", type=int, default=2)
    ap.add_argument("--coordinator", default="localhost:12357")
    a = ap.parse_args()
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    jax.distributed.initialize(a.coordinator, num_processes=a.num_processes, process_id=a.process_id)

    import numpy as np

    import jmpm

    scene = jmpm.scenes.seed_column(cell_size=1.0, t_end=20.0, output_interval=10.0)
    k = 5.52e-5 * np.logspace(-0.5, 0.5, 2 * len(jax.devices()))
    r = jmpm.simulate_batch(jmpm.Params(k=k), scene)
    for shard in r.settlements.addressable_shards:
        rows = range(*shard.index[0].indices(len(k)))
        for i, s in zip(rows, np.asarray(shard.data)):
            one = jmpm.simulate(jmpm.Params(k=k[i]), scene)
            diff = float(np.max(np.abs(s - np.asarray(one.settlements))))
            print(f"process {a.process_id} ({len(jax.local_devices())} of {len(jax.devices())} devices): member {i}, "
                  f"final settlement {s[-1, 0] * 1e3:.4f} mm, batch - single {diff:.1e} m", flush=True)
            assert diff <= 1e-12


if __name__ == "__main__":
    main()
