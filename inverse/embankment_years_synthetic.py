"""Calibrate the clay's k and E under the staged embankment from a synthetic two-year record.

    python inverse/embankment_years_synthetic.py [--noise 0.02] [--out out] [--steps 25]

`examples/embankment_years.toml` in the implicit mode (73 steps of 10 days): synthetic settlement
(centre, toe, beyond the toe) and piezometer histories are made with k = 1e-9 m/s, E = 2000 kPa,
optionally with Gaussian noise; the fit starts a factor of 3 off in each.  Gradients go through the
implicit steps by the implicit function theorem (`jmpm.implicit`).  Prints the fit with standard
errors and writes a plot.
"""

import argparse
import os

import jax

jax.config.update("jax_enable_x64", True)

import jmpm  # noqa: E402
from jmpm import inverse  # noqa: E402
from jmpm.analysis.plotting import plot_calibration  # noqa: E402
from jmpm.problem.scenefile import load_scene  # noqa: E402

jmpm.xla.tune()  # XLA's CPU options for the step (`jmpm.xla`), before the first computation

HERE = os.path.dirname(os.path.abspath(__file__))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--noise", type=float, default=0.0)
    ap.add_argument("--out", default="out")
    ap.add_argument("--steps", type=int, default=25)
    a = ap.parse_args()
    scene = load_scene(os.path.join(HERE, "..", "examples", "embankment_years.toml"))
    truth = {"k": 1e-9, "E": 2000.0}
    obs = inverse.synthetic(scene, jmpm.Params(**truth), noise=a.noise, seed=1, sensors=[0, 1, 2])
    start = jmpm.Params(k=3 * truth["k"], E=truth["E"] / 3)
    cal = inverse.calibrate(scene, obs, start, steps=a.steps, bounds={"k": (1e-11, 1e-7), "E": (100.0, 2e4)},
                            callback=lambda i, f, p: print(f"  iter {i:3d}  misfit {f:.4g}  k {p['k']:.4g}  E {p['E']:.5g}",
                                                           flush=True))
    print(f"noise {a.noise:.0%}: " + ", ".join(
        f"{n} = {cal.fitted[n]:.5g} ± {cal.std_errors[n]:.2g} (truth {truth[n]:.5g}, error {cal.fitted[n] / truth[n] - 1:+.2%})"
        for n in cal.names))
    os.makedirs(a.out, exist_ok=True)
    path = plot_calibration(cal, scene, obs, jmpm.simulate(cal.params, scene),
                            os.path.join(a.out, f"calibration_embankment_years_noise{a.noise:g}.png"), truth=truth)
    print("wrote", path)


if __name__ == "__main__":
    main()
