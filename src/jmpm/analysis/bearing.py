"""Bearing capacity from a rigid footing's load-settlement curve: the width the footing loads on the
grid, its mean pressure and curve, and the collapse load read by rules without a stiffness of their
own.

The width.  A `jmpm.RigidFooting` on ``x0 <= x <= x1`` moves the grid nodes in that range
(`jmpm.boundary.footing`).  Each driven node's push is the integral of the base pressure against
its shape function, so it carries the pressure of its tributary strip, ``x_I - h/2 .. x_I + h/2``
(clipped to the grid): the footing loads the union of its nodes' strips, `loaded_width`.  Where an
edge of the footing lies on a node, that is half a cell wider than ``x1 - x0`` at that edge (a
half model's edge on a node: ``x1 + h/2``), and the force over ``x1 - x0`` overstates the pressure
by about ``h / (2 (x1 - x0))``; where the edge lies at a cell's mid-point the two widths agree.
The mean pressure of the footing is its force over the loaded width (`footing_pressure`); in an
axisymmetric scene over the loaded area per radian, (r_hi^2 - r_lo^2) / 2 of the same strips
(`loaded_area`: a circular footing's force per radian over its area per radian).

The curve.  `Result.footing_force` is the mean force over each output interval; `footing_curve`
pairs it with the mean settlement over that interval.

The rules (docs/theory/footings.md, "Reading a collapse load").  Past collapse a run's force keeps
rising with the settlement (the footing embeds, the ground beside it heaves), and a soil reaches
its knee at a settlement of a few times q_u B / E.  `load_at_settlement` takes the largest load up
to a settlement fixed as a fraction of the width (0.05 B): a stiff soil with the rise up to it, a
soft one at the end of its transition; a soil whose knee lies beyond it reads far too low.
`collapse_load` takes the load where the tangent stiffness first falls below a fraction of the
initial one: any soil at its knee, a soft soil after more of the rise than a stiff one.
`quasi_static_velocity` is an explicit push slow enough that the curve is the quasi-static one.
"""

from __future__ import annotations

import numpy as np


def _loaded_strip(scene, i: int) -> tuple[float, float]:
    """(lo, hi) [m]: the union of footing i's driven nodes' tributary strips ``x_I +- h/2``, clipped
    to the grid."""
    gr = scene.grid
    h, x_grid = gr.cell_size, gr.origin[0]
    _, cols = scene.footing_row(i)
    x = x_grid + h * np.asarray(cols, float)
    return max(float(x.min()) - 0.5 * h, x_grid), min(float(x.max()) + 0.5 * h, x_grid + h * gr.shape[0])


def loaded_width(scene, i: int = 0) -> float:
    """The width [m] that footing i of `scene` loads on the grid: the union of its driven nodes'
    tributary strips ``x_I +- h/2``, clipped to the grid (module docstring)."""
    lo, hi = _loaded_strip(scene, i)
    return hi - lo


def loaded_area(scene, i: int = 0) -> float:
    """The area footing i of `scene` loads, as its force is counted: the `loaded_width` [m2 per m] in
    plane strain; in axisymmetry the annulus (or disc) of the same strips per radian,
    (r_hi^2 - r_lo^2) / 2 [m2/rad]."""
    lo, hi = _loaded_strip(scene, i)
    return 0.5 * (hi**2 - lo**2) if scene.axisymmetric else hi - lo


def footing_pressure(result, i: int = 0) -> np.ndarray:
    """(n_frames,) mean pressure [kPa] under footing i of a `Result`: its force (`Result.footing_force`,
    the mean over each output interval) over its `loaded_area` (the loaded width in plane strain)."""
    return np.asarray(result.footing_force[:, i], float) / loaded_area(result.scene, i)


def footing_curve(result, i: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Footing i's load-settlement curve from a `Result`: (settlement (n,) [m], pressure (n,) [kPa]),
    each frame's mean pressure (`footing_pressure`: the mean over its output interval) paired with
    the mean settlement over that interval, (s_{k-1} + s_k) / 2 (the first frame, at rest: 0, 0).
    The frame's end settlement would put each pressure half an interval late: a steep branch then
    reads too soft (the first frame's secant half the initial stiffness)."""
    s = np.asarray(result.footing_settlement[:, i], float)
    q = footing_pressure(result, i)
    mid = np.concatenate([s[:1], 0.5 * (s[1:] + s[:-1])])
    return mid, q


def collapse_load(settlement, load, fraction: float = 0.05, min_points: int = 3) -> float:
    """The collapse load of a load-settlement curve: the load where its tangent stiffness first falls
    below `fraction` of the initial one.

    Args:
        settlement: (n,) increasing settlements [m], the first 0 (any unit: only ratios are used).
        load: (n,) loads (force or pressure) at those settlements, the first 0.
        fraction: the tangent stiffness, as a fraction of the initial stiffness, at which the
            curve counts as collapsed [-].
        min_points: the tangent is the slope of a least-squares line through this many successive
            points (the output frames carry the ringing of the push).

    Returns:
        The largest load up to the centre of the first window whose slope is at or below
        ``fraction`` x the initial stiffness (the secant to the first frame): the window's slope is
        the tangent at its centre, and a curve that softens before is read at its peak.  Raises
        ValueError where the curve never flattens that far: push further.
    """
    s = np.asarray(settlement, float)
    q = np.asarray(load, float)
    if s.ndim != 1 or s.shape != q.shape or len(s) < min_points + 1:
        raise ValueError(f"collapse_load needs two equal 1-D arrays of more than {min_points} points")
    if np.any(np.diff(s) <= 0):
        raise ValueError("collapse_load: the settlements must increase")
    k0 = (q[1] - q[0]) / (s[1] - s[0])
    if not k0 > 0:
        raise ValueError(f"collapse_load: the initial stiffness {k0:g} is not positive")
    for j in range(1, len(s) - min_points + 1):
        win = slice(j, j + min_points)
        slope = np.polyfit(s[win], q[win], 1)[0]
        if slope <= fraction * k0:
            return float(np.max(q[: j + min_points // 2 + 1]))
    raise ValueError(f"collapse_load: the tangent stiffness never falls below {fraction:g} of the initial one "
                     f"(last window's slope {slope / k0:.3g} of it): push the footing further")


def load_at_settlement(settlement, load, limit: float) -> float:
    """The largest load of a load-settlement curve up to the settlement `limit` (the curve read
    linearly between frames at the limit): a collapse load by a settlement criterion, with `limit`
    a fraction of the footing's width (0.05 B: docs/theory/footings.md).

    Args:
        settlement: (n,) increasing settlements [m], the first 0; load: (n,) loads there;
        limit: the settlement [m] up to which the curve is read, within the curve.

    Returns:
        The largest load on 0 <= s <= limit, in the unit of `load`.  Raises ValueError where the
        curve stops short of the limit: push further.
    """
    s = np.asarray(settlement, float)
    q = np.asarray(load, float)
    if s.ndim != 1 or s.shape != q.shape or len(s) < 2:
        raise ValueError("load_at_settlement needs two equal 1-D arrays of at least two points")
    if np.any(np.diff(s) <= 0):
        raise ValueError("load_at_settlement: the settlements must increase")
    if not 0 < limit <= s[-1] * (1 + 1e-12):
        raise ValueError(f"load_at_settlement: the curve ends at s = {s[-1]:g}, short of the limit {limit:g}: "
                         f"push the footing further")
    inside = q[s <= limit]
    return float(max(np.max(inside), np.interp(limit, s, q)))


def quasi_static_velocity(E: float, nu: float, rho: float, strength: float, impedance: float = 0.25) -> float:
    """The push [m/s] of an explicit footing run that stays quasi-static: the one whose impedance
    stress rho c_p v is `impedance` x the soil's `strength` (c_p = sqrt(M / rho) the P-wave speed,
    M = E (1 - nu) / ((1 + nu) (1 - 2 nu)) the constrained modulus).  A push started at v sends a
    wave of rho c_p v into the soil; where that is a sizeable part of the strength, the curve past
    collapse rises above the quasi-static one (docs/theory/footings.md).

    Args:
        E [kPa], nu [-], rho [Mg/m3]: the soil's elasticity and density; strength [kPa]: its
            cohesion / undrained strength; impedance [-]: rho c_p v / strength.
    """
    if not (E > 0 and -1 < nu < 0.5 and rho > 0 and strength > 0 and impedance > 0):
        raise ValueError(f"quasi_static_velocity needs E, rho, strength, impedance > 0 and -1 < nu < 0.5, got "
                         f"E={E}, nu={nu}, rho={rho}, strength={strength}, impedance={impedance}")
    m = E * (1 - nu) / ((1 + nu) * (1 - 2 * nu))
    return impedance * strength / (rho * (m / rho) ** 0.5)


def observed_order(h, value, exact=None):
    """Observed order of convergence and Richardson extrapolation of a refinement sequence.

    Args:
        h: (n,) cell sizes, coarse to fine, at a constant ratio.
        value: (n,) the quantity at each.
        exact: the exact value if known: the orders are then those of the errors between
            successive pairs, log(e_k / e_k+1) / log(h_k / h_k+1).

    Returns:
        dict: ``order`` (n - 1,) the pairwise orders (with `exact`; NaN where an error changes
        sign or vanishes) or (n - 2,) from three successive values (without it); ``richardson``
        (n - 1,) the extrapolation of each successive pair at the order ``p`` used (the mean of the
        finite orders, 1 where there is none): v_fine + (v_fine - v_coarse) / (r^p - 1).
    """
    h = np.asarray(h, float)
    v = np.asarray(value, float)
    r = h[:-1] / h[1:]
    if exact is not None:
        e = v - exact
        with np.errstate(divide="ignore", invalid="ignore"):
            order = np.where(e[:-1] * e[1:] > 0, np.log(np.abs(e[:-1] / e[1:])) / np.log(r), np.nan)
    else:
        d = np.diff(v)
        with np.errstate(divide="ignore", invalid="ignore"):
            order = np.where(d[:-1] * d[1:] > 0, np.log(np.abs(d[:-1] / d[1:])) / np.log(r[1:]), np.nan)
    finite = order[np.isfinite(order)]
    p = float(np.mean(finite)) if len(finite) else 1.0
    richardson = v[1:] + (v[1:] - v[:-1]) / (r**p - 1)
    return dict(order=order, p=p, richardson=richardson)


__all__ = ["collapse_load", "footing_curve", "footing_pressure", "load_at_settlement", "loaded_area", "loaded_width",
           "observed_order", "quasi_static_velocity"]
