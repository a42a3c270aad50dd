"""Calibrate k and E on seed_column from synthetic data made with known values.

    python inverse/seed_column_synthetic.py [--noise 0.02] [--out out] [--fast]

Synthetic settlement and piezometer histories are computed with k = 5.52e-5 m/s, E = 4350 kPa
(the paper's values), optionally with Gaussian noise (relative to each history's magnitude);
the fit starts a factor of 3 off in each parameter.  Prints the fit with standard errors and
writes a plot.  --fast uses 1 m cells and 1000 s (for a quick look).
"""

import argparse
import os

import jax

jax.config.update("jax_enable_x64", True)

import jmpm  # noqa: E402
from jmpm import inverse  # noqa: E402
from jmpm.analysis.plotting import plot_calibration  # noqa: E402

jmpm.xla.tune()  # XLA's CPU options for the step (`jmpm.xla`), before the first computation


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--noise", type=float, default=0.0)
    ap.add_argument("--out", default="out")
    ap.add_argument("--fast", action="store_true")
    ap.add_argument("--steps", type=int, default=30)
    a = ap.parse_args()
    if a.fast:
        scene = jmpm.scenes.seed_column(cell_size=1.0, dt=0.016, t_end=1000.0, output_interval=20.0)
    else:
        scene = jmpm.scenes.seed_column(cell_size=0.5, dt=0.004, t_end=3000.0, output_interval=20.0)
    truth = {"k": 5.52e-5, "E": 4350.0}
    obs = inverse.synthetic(scene, jmpm.Params(**truth), noise=a.noise, seed=1, sensors=[0, 5, 8])
    start = jmpm.Params(k=3 * truth["k"], E=truth["E"] / 3)
    cal = inverse.calibrate(scene, obs, start, steps=a.steps, bounds={"k": (1e-7, 1e-3), "E": (100.0, 2e4)},
                            callback=lambda i, f, p: print(f"  iter {i:3d}  misfit {f:.4g}  k {p['k']:.4g}  E {p['E']:.5g}"))
    print(f"noise {a.noise:.0%}: " + ", ".join(
        f"{n} = {cal.fitted[n]:.5g} ± {cal.std_errors[n]:.2g} (truth {truth[n]:.5g}, error {cal.fitted[n] / truth[n] - 1:+.2%})"
        for n in cal.names))
    os.makedirs(a.out, exist_ok=True)
    path = plot_calibration(cal, scene, obs, jmpm.simulate(cal.params, scene),
                            os.path.join(a.out, f"calibration_seed_column_noise{a.noise:g}.png"), truth=truth)
    print("wrote", path)


if __name__ == "__main__":
    main()
