"""Staged construction: bodies placed (a fill in lifts) or removed (an excavation) during a run.

A `Stage` names bodies (`jmpm.Rectangle(..., name=...)`, `jmpm.Polygon(..., name=...)`) to activate
or deactivate from its `start` over its `duration`.  Each material point carries an activation weight
w(t) in [0, 1], that of the body it belongs to (the last body in `Scene.bodies` that contains it): 1
for a body no stage names; for a body a stage activates, 0 before the stage's start, rising linearly
to 1 over its duration; for a body a stage deactivates, falling linearly from 1 to 0 over it.  The
weight scales the point's share of everything it carries to the grid: its mass, its weight, its
stress's nodal force (so its stiffness) and its volume in the cells' pressure field (a cell that
holds only inactive points is outside the soil: empty, drained at its faces).

While a body is inactive (w = 0 at the end of a step) its points hold the stress of their own weight
at their activation, zero excess pore pressure and an undeformed domain, and they move with the
grid (over the settled ground they sit on).  Their stress at activation is the geostatic stress of
the bodies in place once the stage has started (itself and every body active before it; the
ground's K0 rule: sigma'_v the weight of the column above the point, sigma'_h = K0 sigma'_v), so a
lift placed on a settled ground is in equilibrium under its own weight from its first step, while
the weight it adds reaches the ground below gradually, as w rises: the ground's excess pore
pressure and consolidation follow.  A body deactivated loses its weight and stiffness the same way.
The ground active at t = 0 starts from the geostatic stress of the bodies active at t = 0 only.

Units: times in s.
"""

from __future__ import annotations

from dataclasses import dataclass

from jmpm.problem.checks import ConfigError, as_items, finite_value, require

__all__ = ["Stage", "check_stages", "body_weights", "activation_time", "present_at", "permanent"]


@dataclass(frozen=True)
class Stage:
    """A construction stage: bodies activated (placed) or deactivated (removed).

    Args:
        start: when the stage begins [s], >= 0.
        duration: how long the weight of its bodies takes to ramp in (or out), linearly [s], > 0.
        activate: names of the bodies it places (`Rectangle.name`, `Polygon.name`; every body of
            that name).
        deactivate: names of the bodies it removes.
        name: a label (`jmpm plot` marks the stages' starts on time axes).
    """

    start: float
    duration: float
    activate: tuple[str, ...] = ()
    deactivate: tuple[str, ...] = ()
    name: str = ""

    def __post_init__(self):
        object.__setattr__(self, "start", finite_value("stage.start", self.start))
        object.__setattr__(self, "duration", finite_value("stage.duration", self.duration))
        require(self.start >= 0, f"stage.start must be >= 0 s (the time from the run's start), got {self.start}")
        require(self.duration > 0, f"stage.duration must be > 0 s (the time its weight ramps over), got {self.duration}")
        for field in ("activate", "deactivate"):
            value = getattr(self, field)
            names = (value,) if isinstance(value, str) else as_items(f"stage.{field}", value)
            require(all(isinstance(n, str) and n for n in names),
                     f"stage.{field} must be a list of body names (non-empty strings), got {value!r}")
            object.__setattr__(self, field, tuple(names))
        require(self.activate or self.deactivate, "a stage needs bodies to activate or deactivate")
        require(isinstance(self.name, str), f"stage.name must be a string, got {self.name!r}")

    @property
    def end(self) -> float:
        """When its ramp ends [s]."""
        return self.start + self.duration


def check_stages(stages, body_names: tuple[str, ...]) -> tuple[Stage, ...]:
    """`Scene.stages` checked against the bodies' names: each a `Stage`, every name it gives a body's,
    each body activated at most once and deactivated at most once (not both in one stage), a
    deactivation not before the body's activation has ended.

    Raises:
        ConfigError: naming the stage and the body.
    """
    stages = as_items("stages", stages, single=(Stage,))
    known = {n for n in body_names if n}
    on, off = {}, {}
    for i, s in enumerate(stages):
        require(isinstance(s, Stage), f"stages[{i}] must be a jmpm.Stage, got {type(s).__name__}")
        for field, seen in (("activate", on), ("deactivate", off)):
            for n in getattr(s, field):
                if n not in known:
                    have = ", ".join(repr(b) for b in sorted(known)) or "none"
                    raise ConfigError(f"stages[{i}].{field}: no body is named {n!r} (the bodies' names: {have}); "
                                      "name the body (Rectangle(..., name=...), name = ... in [[bodies]]) or fix the name")
                require(n not in seen, f"stages[{i}].{field}: the body {n!r} is {field}d by stages[{seen.get(n)}] "
                        f"already: each body is {field}d at most once, drop it from one of the two (or give the "
                        "bodies different names)")
                seen[n] = i
        both = sorted(set(s.activate) & set(s.deactivate))
        if both:
            raise ConfigError(f"stages[{i}] both activates and deactivates {both[0]!r}: place it in one stage and "
                              "remove it in a later one")
    for n, j in off.items():
        if n in on:
            a, d = stages[on[n]], stages[j]
            require(d.start >= a.end - 1e-9 * max(1.0, a.end),
                    f"stages[{j}].start = {d.start:g} s deactivates {n!r} before its activation (stages[{on[n]}], "
                    f"{a.start:g} .. {a.end:g} s) has ended: start its removal at {a.end:g} s or later")
    return stages


def body_weights(stages: tuple[Stage, ...], name: str) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """The activation weight of a body called `name` as a piecewise-linear table (times [s], values
    [-]), held constant outside it: 1 throughout for a body no stage names."""
    times, values = [], []
    act = next((s for s in stages if name and name in s.activate), None)
    deact = next((s for s in stages if name and name in s.deactivate), None)
    if act is not None:
        times += [act.start, act.end]
        values += [0.0, 1.0]
    if deact is not None:
        times += [deact.start, deact.end]
        values += [1.0, 0.0]
    if not times:
        return (0.0,), (1.0,)
    if act is not None and deact is not None and deact.start <= act.end:  # back to back: one point
        times, values = [act.start, act.end, deact.end], [0.0, 1.0, 0.0]
    return tuple(times), tuple(values)


def activation_time(stages: tuple[Stage, ...], name: str) -> float | None:
    """When a body called `name` is placed [s] (its activating stage's start), or None if it is in place
    from t = 0 (no stage activates it)."""
    act = next((s for s in stages if name and name in s.activate), None)
    return None if act is None else act.start


def present_at(stages: tuple[Stage, ...], names: tuple[str, ...], t: float) -> list[bool]:
    """Which bodies (by their names, in order) are in place once the stages starting at or before t [s]
    have started: not yet activated ones out, those whose deactivation has started out."""
    out = []
    for n in names:
        a = activation_time(stages, n)
        d = next((s.start for s in stages if n and n in s.deactivate), None)
        out.append((a is None or a <= t) and (d is None or d > t))
    return out


def permanent(stages: tuple[Stage, ...], names) -> list[bool]:
    """Which bodies (by their names, in order) no stage activates or deactivates: the ground in place
    throughout, on whose top surface the settlement gauges of a staged scene stand (a settlement
    plate under a fill, the floor of an excavation)."""
    named = {n for s in stages for n in s.activate + s.deactivate}
    return [not (n and n in named) for n in names]
