"""Inverse calibration of material parameters (default k and E) from measured histories.

Observations are settlement histories (per gauge) and/or pore-pressure histories (per sensor),
each with its own time stamps [s] and noise level (standard deviation, in the data's units) or
weights.  The misfit is the weighted least-squares

    loss(theta) = 1/2 sum_i ((model_i(theta) - obs_i) / sigma_i)^2,

with the model read from `jmpm.simulate` and interpolated linearly to the observation times.
Parameters are optimised in log space (theta = log value), optionally inside bounds
(theta = log lo + (log hi - log lo) * sigmoid(phi)), with optax (Adam or L-BFGS).  Gradients go
through the whole time loop (`jax.value_and_grad`, checkpointed scan, implicit CG adjoint).

At the optimum, standard errors come from the Gauss-Newton approximation of the Hessian,
cov(log p) = s^2 (J^T J)^-1 with J the Jacobian of the weighted residuals (forward mode) and s^2 = 1
when noise levels are given (or the reduced chi-square when only weights are).  Standard errors
of the values follow by the delta method: se(p) = p se(log p).
"""

from __future__ import annotations

import csv
import dataclasses
from collections.abc import Sequence

import h5py
import jax
import jax.numpy as jnp
import numpy as np

from jmpm.discretisation import Params
from jmpm.problem.scene import ConfigError, Scene
from jmpm.run.simulate import simulate


@dataclasses.dataclass(frozen=True)
class Series:
    """One observed history.

    Args:
        kind: "settlement" (values in m, positive downward) or "pressure" (kPa).
        index: gauge index (settlement) or sensor index (pressure) in the scene.
        times: (n,) observation times [s].
        values: (n,) observed values.
        sigma: noise standard deviation (scalar or (n,)), in the values' units; None with `weight`.
        weight: relative weight when the noise level is unknown (sigma = 1 / sqrt(weight)).
    """

    kind: str
    index: int
    times: np.ndarray
    values: np.ndarray
    sigma: float | np.ndarray | None = None
    weight: float = 1.0

    def __post_init__(self):
        if not isinstance(self.kind, str) or self.kind not in ("settlement", "pressure"):
            raise ConfigError(f"observation kind must be 'settlement' or 'pressure', got {self.kind!r}")
        if isinstance(self.index, bool) or not isinstance(self.index, (int, np.integer)) or self.index < 0:
            raise ConfigError(f"observation index must be a gauge or sensor number >= 0, got {self.index!r}")
        try:
            t = np.asarray(self.times, float)
            v = np.asarray(self.values, float)
        except (TypeError, ValueError, OverflowError):
            raise ConfigError("observation times and values must be arrays of numbers") from None
        if t.shape != v.shape or t.ndim != 1 or len(t) == 0:
            raise ConfigError("observation times and values must be 1-D arrays of the same length")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(v))):
            raise ConfigError("observations contain NaN or infinite values")
        if np.any(np.diff(t) < 0):
            raise ConfigError("observation times must not decrease")
        if self.sigma is not None:
            try:
                sig = np.broadcast_to(np.asarray(self.sigma, float), v.shape)
            except (TypeError, ValueError):
                raise ConfigError("observation sigma must be a number or one per value") from None
            if not np.all(np.isfinite(sig) & (sig > 0)):
                raise ConfigError("observation sigma (noise level) must be finite and > 0")
        if isinstance(self.weight, bool) or not isinstance(self.weight, (int, float)) or not (
                np.isfinite(self.weight) and self.weight > 0):
            raise ConfigError(f"observation weight must be a number > 0, got {self.weight!r}")
        object.__setattr__(self, "index", int(self.index))
        object.__setattr__(self, "times", t)
        object.__setattr__(self, "values", v)

    @property
    def noise_given(self) -> bool:
        return self.sigma is not None

    def sigmas(self) -> np.ndarray:
        s = (1.0 / np.sqrt(self.weight)) if self.sigma is None else self.sigma
        return np.broadcast_to(np.asarray(s, float), self.values.shape)


def series_from_csv(path, kind, index=0, sigma=None, time_column="time", value_column=None) -> Series:
    """Read one history from a CSV file with a header (time [s], value) -> `Series`."""
    try:
        with open(path, newline="") as f:
            reader = csv.DictReader(f)
            rows = list(reader)
            cols = list(reader.fieldnames or [])
    except (OSError, UnicodeDecodeError, csv.Error) as e:
        raise ConfigError(f"cannot read observations from {path}: {e}") from None
    if not rows:
        raise ConfigError(f"{path}: no data rows")
    if time_column not in cols:
        raise ConfigError(f"{path}: no column {time_column!r} (columns: {', '.join(map(str, cols))})")
    if value_column is None:
        others = [c for c in cols if c != time_column]
        if not others:
            raise ConfigError(f"{path}: no value column beside {time_column!r}")
        value_column = others[0]
    elif value_column not in cols:
        raise ConfigError(f"{path}: no column {value_column!r} (columns: {', '.join(map(str, cols))})")
    try:
        t = [float(r[time_column]) for r in rows]
        v = [float(r[value_column]) for r in rows]
    except (TypeError, ValueError) as e:
        raise ConfigError(f"{path}: columns {time_column!r}, {value_column!r} must hold numbers in every row "
                          f"({e})") from None
    return Series(kind, index, np.array(t), np.array(v), sigma)


def series_from_hdf5(path, dataset_times, dataset_values, kind, index=0, sigma=None) -> Series:
    """Read one history from two datasets of an HDF5 file -> `Series`."""
    try:
        with h5py.File(path, "r") as f:
            data = []
            for name in (dataset_times, dataset_values):
                ds = f.get(name)
                if not isinstance(ds, h5py.Dataset) or ds.dtype.kind not in "fiu":
                    raise ConfigError(f"{path}: {name!r} is not a numeric dataset")
                data.append(ds[()])
    except ConfigError:
        raise
    except Exception as e:  # not HDF5, damaged, unreadable
        raise ConfigError(f"cannot read observations from {path}: {type(e).__name__}: {e}") from None
    return Series(kind, index, data[0], data[1], sigma)


def synthetic(scene: Scene, params: Params, noise: float = 0.0, seed: int = 0, kinds=("settlement", "pressure"),
              sensors: Sequence[int] | None = None):
    """Observations made by the forward model itself, with relative Gaussian noise.

    noise: standard deviation relative to the largest magnitude of each history (0.02 = 2%).
    Returns a list of `Series` with sigma set to the noise level used (or 1% of the magnitude
    when noise = 0, so that standard errors still have a scale).
    """
    r = simulate(params, scene)
    rng = np.random.default_rng(seed)
    t = np.asarray(r.times)
    out = []
    if "settlement" in kinds:
        for g in range(len(scene.gauges)):
            v = np.asarray(r.settlements[:, g])
            s = (noise or 0.01) * np.max(np.abs(v))
            out.append(Series("settlement", g, t, v + (rng.normal(0, s, v.shape) if noise else 0), sigma=s))
    if "pressure" in kinds:
        for j in sensors if sensors is not None else range(len(scene.sensors)):
            v = np.asarray(r.pore_pressure[:, j])
            s = (noise or 0.01) * np.max(np.abs(v))
            out.append(Series("pressure", j, t, v + (rng.normal(0, s, v.shape) if noise else 0), sigma=s))
    return out


@dataclasses.dataclass
class Calibration:
    """Result of `calibrate`.

    fitted: {name: value} in physical units (k [m/s], E [kPa], ...).
    params: the fitted `jmpm.Params`.
    std_errors: {name: standard error} in physical units (delta method from log space).
    log_covariance: (n, n) covariance of the log-parameters (Gauss-Newton).
    loss_history, param_history: per iteration (values in physical units).
    n_iter: iterations run; converged: the gradient norm fell below gtol or the misfit stopped
    changing (ftol).
    starts: with ``calibrate(..., starts=N)``, one dict per start (start and fitted {name: value},
    loss, n_iter, converged, failed), in start order; the best one is the result.  [] for one start.
    """

    fitted: dict
    params: Params
    std_errors: dict
    log_covariance: np.ndarray
    loss_history: list
    param_history: list
    n_iter: int
    converged: bool
    names: tuple
    starts: list = dataclasses.field(default_factory=list)


class _Problem:
    """The misfit as a function of the unconstrained vector phi."""

    def __init__(self, scene, observations, base: Params, names, bounds):
        self.scene, self.names = scene, tuple(names)
        self.base = base
        self._compiled = None  # (value_and_grad, update), jitted on first use (`compiled`)
        self.obs = list(observations)
        if not self.obs:
            raise ConfigError("calibrate needs at least one observed history")
        for o in self.obs:
            n_max = len(scene.gauges) if o.kind == "settlement" else len(scene.sensors)
            if not 0 <= o.index < n_max:
                raise ConfigError(f"{o.kind} observation index {o.index} is not in the scene (has {n_max})")
            if o.times.min() < 0 or o.times.max() > scene.frame_times[-1] + 1e-9:
                raise ConfigError(f"{o.kind} observation times must lie within the simulated 0..{scene.t_end} s")
        self.bounds = {}
        have = tuple(base.flat(scene))
        for n in self.names:
            if n not in have:
                raise ConfigError(f"cannot fit {n!r}: the scene's parameters are {', '.join(have)} ('E[1]': the "
                                  "value of scene.materials[1], see jmpm.Params)")
            lo, hi = (bounds or {}).get(n, (None, None))
            if lo is not None and not (0 < lo < hi):
                raise ConfigError(f"bounds for {n} must satisfy 0 < lo < hi, got {(lo, hi)}")
            self.bounds[n] = (lo, hi)
        self.t_model = jnp.asarray(scene.frame_times)

    def to_log(self, phi):
        out = []
        for i, n in enumerate(self.names):
            lo, hi = self.bounds[n]
            if lo is None:
                out.append(phi[i])
            else:
                out.append(jnp.log(lo) + (jnp.log(hi) - jnp.log(lo)) * jax.nn.sigmoid(phi[i]))
        return jnp.stack(out)

    def from_log(self, logp):
        phi = []
        for i, n in enumerate(self.names):
            lo, hi = self.bounds[n]
            if lo is None:
                phi.append(logp[i])
            else:
                u = (logp[i] - np.log(lo)) / (np.log(hi) - np.log(lo))
                u = np.clip(u, 1e-6, 1 - 1e-6)
                phi.append(np.log(u / (1 - u)))
        return jnp.asarray(np.array(phi, float))

    def params_of(self, logp) -> Params:
        return self.base.with_flat({n: jnp.exp(logp[i]) for i, n in enumerate(self.names)})

    def residuals_log(self, logp, throw=True):
        r = simulate(self.params_of(logp), self.scene, throw=throw)
        res = []
        for o in self.obs:
            hist = r.settlements[:, o.index] if o.kind == "settlement" else r.pore_pressure[:, o.index]
            model = jnp.interp(jnp.asarray(o.times), self.t_model, hist)
            res.append((model - jnp.asarray(o.values)) / jnp.asarray(o.sigmas()))
        res = jnp.concatenate(res)
        if not throw:  # a failed run (one start of a batch) reads NaN instead of raising for all
            res = jnp.where(r.status == 0, res, jnp.nan)
        return res

    def loss(self, phi, throw=True):
        r = self.residuals_log(self.to_log(phi), throw)
        return 0.5 * jnp.sum(r**2)

    def compiled(self, opt, optimizer: str):
        """The jitted misfit-and-gradient and optimiser update, built once per problem (every start
        of a calibration in turn reuses the compiled programs)."""
        if self._compiled is None:
            value_and_grad = jax.jit(jax.value_and_grad(self.loss))
            if optimizer == "lbfgs":
                # jitted once: the line search inside calls the (compiled) forward model
                update = jax.jit(lambda g, s, x, v: opt.update(g, s, x, value=v, grad=g, value_fn=self.loss))
            else:
                update = jax.jit(lambda g, s, x, v: opt.update(g, s, x))
            self._compiled = (value_and_grad, update)
        return self._compiled

    def value(self, phi) -> float:
        """The misfit at `phi`, by the compiled misfit-and-gradient where one calibration built it (a
        run of the model and its gradient costs less than compiling the model alone again)."""
        if self._compiled is not None:
            return float(self._compiled[0](phi)[0])
        return float(jax.jit(self.loss)(phi))

    def start_points(self, initial_log, starts: int, spread: float, seed: int) -> np.ndarray:
        """(starts, n) log-parameter starts: the first is `initial_log`; the others a Latin
        hypercube over each name's bounds, or over [initial / spread, initial x spread] unbounded."""
        rng = np.random.default_rng(seed)
        out = np.empty((starts, len(self.names)))
        out[0] = initial_log
        for j, n in enumerate(self.names):
            lo, hi = self.bounds[n]
            a, b = ((np.log(lo), np.log(hi)) if lo is not None else
                    (initial_log[j] - np.log(spread), initial_log[j] + np.log(spread)))
            strata = (rng.permutation(starts - 1) + rng.uniform(size=starts - 1)) / max(starts - 1, 1)
            out[1:, j] = a + (b - a) * strata
        return out


def log_misfit(scene: Scene, observations, base: Params, fit=("k", "E")):
    """The misfit `calibrate` minimises, as a function of the logarithms of the fitted values.

    Args:
        scene, observations: as for `calibrate`.
        base: the `jmpm.Params` the other fields are taken from (None: the scene's).
        fit: the names of the fitted parameters (flat names, as for `calibrate`).

    Returns:
        f(log_values) -> 1/2 sum ((model - obs) / sigma)^2, with log_values the (len(fit),) natural
        logarithms of the fitted values in the order of `fit`: a JAX function, so `jax.grad(f)` is
        the misfit's gradient through the whole run (log space: d misfit / d ln p = p d misfit / d p).
    """
    prob = _Problem(scene, observations, base, fit, None)
    return lambda log_values: 0.5 * jnp.sum(prob.residuals_log(jnp.asarray(log_values)) ** 2)


def calibrate(scene: Scene, observations, initial: Params, fit=("k", "E"), *, bounds=None, optimizer="lbfgs",
              steps=50, learning_rate=0.1, gtol=1e-6, ftol=1e-12, callback=None, starts: int = 1,
              spread: float = 10.0, seed: int = 0) -> Calibration:
    """Fit parameters of `scene` to observed histories.

    Args:
        scene: the forward model's scene.
        observations: `Series` list (see `synthetic`, `series_from_csv`, `series_from_hdf5`).
        initial: starting `Params` (values of the fitted names must be given and > 0); the other
            fields stay fixed at their values (None: the scene's).
        fit: names of the parameters to fit (default k and E); flat names (`jmpm.Params.flat`): "k[1]" is
            the permeability of scene.materials[1], a layer with its own material.
        bounds: optional {name: (lo, hi)} in physical units.
        optimizer: "lbfgs" (optax.lbfgs with its zoom line search) or "adam".
        steps: maximum iterations.  learning_rate: Adam's step in log space.
            The scene's dt must stay stable over the whole search range: bound E so that
            dt <= jmpm.stable_dt(scene, Params(E=E_max)).
        gtol: stop when the gradient norm (in log space) falls below this.
        ftol: or when the misfit changed by less than ftol (relative) over the last iteration.
        callback: optional f(iteration, loss, {name: value}) called every iteration (with several
            starts batched: f(iteration, losses (starts,), {name: values (starts,)}); run in turn,
            as for one start, start after start).
        starts: run this many optimisations from different starting values and return the best: as
            one batch (`jax.vmap` of the misfit and its gradient over the starts: one compiled
            program, the step's cost shared), or in turn for an implicit scene (its Newton solves
            call the host, which serialises a batch member by member).  The first start is
            `initial`; the others fill each fitted name's bounds (or [initial / spread, initial x
            spread] where a name has none) as a Latin hypercube in log space drawn with `seed`.  A
            start whose run fails (an unstable E, say) is dropped; the others go on.  Each start
            stops on its own criteria.
        spread, seed: the range and the draw of the starts (above).

    Returns:
        `Calibration` with fitted values, loss/parameter histories and standard errors (of the best
        start; `Calibration.starts` lists every start's outcome).
    """
    prob = _Problem(scene, observations, initial, fit, bounds)
    start = []
    flat = initial.flat(scene)
    for n in prob.names:
        v = flat[n]
        if not float(v) > 0:
            raise ConfigError(f"initial {n} must be > 0, got {v}")
        start.append(np.log(float(v)))
    if isinstance(starts, bool) or not isinstance(starts, (int, np.integer)) or starts < 1:
        raise ConfigError(f"starts must be an integer >= 1, got {starts!r}")
    if not (isinstance(spread, (int, float)) and spread > 1):
        raise ConfigError(f"spread must be a number > 1 (a factor), got {spread!r}")
    try:
        import optax  # the optional `inverse` extra: refused with its install line if absent
    except ImportError:
        raise ConfigError("calibrate needs optax: pip install 'jmpm[inverse]'") from None
    if optimizer == "adam":
        opt = optax.adam(learning_rate)
    elif optimizer == "lbfgs":
        opt = optax.lbfgs()
    else:
        raise ConfigError(f"optimizer must be 'lbfgs' or 'adam', got {optimizer!r}")
    if starts > 1:
        points = prob.start_points(np.array(start), int(starts), spread, seed)
        if getattr(scene.integrator, "kind", None) == "implicit":
            return _calibrate_in_turn(prob, opt, optimizer, points, steps, gtol, ftol, callback)
        return _calibrate_starts(prob, opt, optimizer, points, steps, gtol, ftol, callback)
    return _finish(prob, *_calibrate_one(prob, opt, optimizer, np.array(start), steps, gtol, ftol, callback))


def _calibrate_one(prob: _Problem, opt, optimizer: str, logp0: np.ndarray, steps, gtol, ftol, callback):
    """One optimisation from the log values `logp0`: (phi, losses, path, iterations, converged);
    ConfigError where the misfit or its gradient becomes non-finite."""
    import optax  # the optional `inverse` extra (`calibrate` checked it is installed)

    phi = prob.from_log(logp0)
    value_and_grad, update = prob.compiled(opt, optimizer)
    state = _strong(opt.init(phi))
    losses, path = [], []
    converged = False
    it = 0
    for it in range(1, steps + 1):
        value, grad = value_and_grad(phi)
        if not (np.isfinite(float(value)) and np.all(np.isfinite(np.asarray(grad)))):
            raise ConfigError(f"the misfit or its gradient became non-finite at iteration {it}: "
                              "tighten the bounds or start closer")
        current = {n: float(np.exp(v)) for n, v in zip(prob.names, np.asarray(prob.to_log(phi)))}
        losses.append(float(value))
        path.append(current)
        if callback is not None:
            callback(it, float(value), current)
        stalled = len(losses) > 1 and abs(losses[-2] - losses[-1]) <= ftol * max(abs(losses[-1]), 1e-300)
        if float(jnp.linalg.norm(grad)) < gtol or stalled:
            converged = True
            break
        updates, state = update(grad, state, phi, value)
        phi = optax.apply_updates(phi, updates)
    return phi, losses, path, it, converged


def _calibrate_in_turn(prob: _Problem, opt, optimizer: str, logp0: np.ndarray, steps, gtol, ftol, callback):
    """`calibrate` from each row of `logp0`, one start after another (implicit scenes: their Newton
    solves call the host, which a batch would serialise member by member); the best start's
    `Calibration`, with every start's outcome in `Calibration.starts`."""
    results, table = [], []
    for row in logp0:
        start = {n: float(np.exp(v)) for n, v in zip(prob.names, row)}
        try:
            phi, losses, path, it, converged = _calibrate_one(prob, opt, optimizer, row, steps, gtol, ftol, callback)
        except ConfigError:  # this start's run failed: dropped, the others go on
            table.append(dict(start=start, fitted={}, loss=float("inf"), n_iter=0, converged=False, failed=True))
            results.append(None)
            continue
        table.append(dict(start=start, fitted=path[-1], loss=losses[-1], n_iter=it, converged=converged, failed=False))
        results.append((phi, losses, path, it, converged))
    return _finish(prob, *results[_best_start(np.array([t["loss"] for t in table]))], table)


def _strong(state):
    """The optimiser's state with its weakly typed scalars (optax's initial counters and line-search
    values) made strongly typed, as its update returns them: otherwise the jitted update, which runs
    the whole forward model and its gradient in the line search, compiles twice."""
    return jax.tree_util.tree_map(lambda a: jnp.array(a, dtype=jnp.result_type(a)), state)


def _best_start(final: np.ndarray) -> int:
    """The index of the least final misfit (a failed start's is inf); ConfigError where every start failed."""
    if not np.isfinite(final).any():
        raise ConfigError(f"every one of the {len(final)} starts failed (its run or misfit became non-finite): "
                          "tighten the bounds or start closer")
    return int(np.argmin(final))


def _finish(prob: _Problem, phi, losses: list, path: list, it: int, converged: bool, starts=()) -> Calibration:
    """The `Calibration` at `phi`: the final misfit and the Gauss-Newton standard errors there."""
    logp = prob.to_log(phi)
    final_loss = prob.value(phi)
    J = jax.jacfwd(prob.residuals_log)(logp)
    J = np.asarray(J)
    m, k = J.shape
    s2 = 1.0
    if not all(o.noise_given for o in prob.obs):
        s2 = 2 * final_loss / max(m - k, 1)
    cov = s2 * np.linalg.inv(J.T @ J)
    values = np.exp(np.asarray(logp))
    se = np.sqrt(np.diag(cov)) * values
    fitted = {n: float(v) for n, v in zip(prob.names, values)}
    if not losses or losses[-1] != final_loss:
        losses.append(final_loss)
        path.append(dict(fitted))
    return Calibration(
        fitted=fitted,
        params=prob.params_of(logp),
        std_errors={n: float(s) for n, s in zip(prob.names, se)},
        log_covariance=cov,
        loss_history=losses,
        param_history=path,
        n_iter=it,
        converged=converged,
        names=prob.names,
        starts=list(starts),
    )


def _calibrate_starts(prob: _Problem, opt, optimizer: str, logp0: np.ndarray, steps, gtol, ftol, callback):
    """`calibrate` from each row of `logp0` at once: the misfit, its gradient and the optimiser's
    update vmapped over the starts; a start stops (its values frozen) when it converges or fails."""
    import optax  # the optional `inverse` extra (`calibrate` checked it is installed)

    n_starts = logp0.shape[0]
    phi = jnp.stack([prob.from_log(row) for row in logp0])
    loss = lambda x: prob.loss(x, throw=False)  # noqa: E731  (a failed start reads NaN)
    value_and_grad = jax.jit(jax.vmap(jax.value_and_grad(loss)))
    state = _strong(jax.vmap(opt.init)(phi))
    if optimizer == "lbfgs":
        one = lambda g, s, x, v: opt.update(g, s, x, value=v, grad=g, value_fn=loss)  # noqa: E731
    else:
        one = lambda g, s, x, v: opt.update(g, s, x)  # noqa: E731
    update = jax.jit(jax.vmap(one))
    active = np.ones(n_starts, bool)
    failed = np.zeros(n_starts, bool)
    converged = np.zeros(n_starts, bool)
    n_iter = np.zeros(n_starts, int)
    losses = [[] for _ in range(n_starts)]
    paths = [[] for _ in range(n_starts)]
    for it in range(1, steps + 1):
        values, grads = value_and_grad(phi)
        values, grads = np.asarray(values), np.asarray(grads)
        logp = np.asarray(jax.vmap(prob.to_log)(phi))
        bad = active & ~(np.isfinite(values) & np.all(np.isfinite(grads), axis=1))
        failed |= bad
        active &= ~bad
        if bad.any() and active.any():
            # a failed start's slot computes a copy of a live one from now on: its NaN would keep the
            # batch's line search running to its cap every iteration (its own record stays as it was)
            donor = int(np.flatnonzero(active)[0])
            idx = jnp.asarray(np.where(failed, donor, np.arange(n_starts)))
            phi, state = phi[idx], jax.tree_util.tree_map(lambda a, idx=idx: a[idx], state)
            values, grads = values[np.asarray(idx)], grads[np.asarray(idx)]
        for i in np.flatnonzero(active):
            losses[i].append(float(values[i]))
            paths[i].append({n: float(np.exp(v)) for n, v in zip(prob.names, logp[i])})
            n_iter[i] = it
            stalled = len(losses[i]) > 1 and abs(losses[i][-2] - losses[i][-1]) <= ftol * max(abs(losses[i][-1]), 1e-300)
            if np.linalg.norm(grads[i]) < gtol or stalled:
                converged[i] = True
        active &= ~converged
        if callback is not None:
            callback(it, values, {n: np.exp(logp[:, j]) for j, n in enumerate(prob.names)})
        if not active.any():
            break
        updates, new_state = update(jnp.asarray(grads), state, phi, jnp.asarray(values))
        keep = jnp.asarray(active)
        phi = jnp.where(keep[:, None], optax.apply_updates(phi, updates), phi)
        state = jax.tree_util.tree_map(
            lambda new, old, keep=keep: jnp.where(keep.reshape((-1,) + (1,) * (new.ndim - 1)), new, old), new_state, state)
    final = np.array([losses[i][-1] if losses[i] else np.inf for i in range(n_starts)])
    final[failed] = np.inf
    best = _best_start(final)
    table = [dict(start={n: float(np.exp(v)) for n, v in zip(prob.names, logp0[i])},
                  fitted=paths[i][-1] if paths[i] else {}, loss=float(final[i]), n_iter=int(n_iter[i]),
                  converged=bool(converged[i]), failed=bool(failed[i])) for i in range(n_starts)]
    return _finish(prob, phi[best], losses[best], paths[best], int(n_iter[best]), bool(converged[best]), table)


__all__ = ["Series", "Calibration", "calibrate", "log_misfit", "synthetic", "series_from_csv", "series_from_hdf5"]
