"""Time units for reading results: a run of two years is read in years, not in seconds."""

from __future__ import annotations

from jmpm.problem.checks import ConfigError

TIME_UNITS = {"s": 1.0, "min": 60.0, "h": 3600.0, "day": 86400.0, "year": 365.25 * 86400.0}
# how many of a unit a run must span for "auto" to choose it (`pick_time_unit`)
_LEAST_SPAN = {"min": 5.0, "h": 3.0, "day": 2.0, "year": 1.5}


def pick_time_unit(t_end: float, unit: str = "auto") -> tuple[str, float]:
    """(name, seconds per unit) of the time axis of a run of length `t_end` [s].

    ``unit="auto"`` picks the largest unit the run spans enough of to read well: a year from 1.5
    years on, a day from 2 days, an hour from 3 hours, a minute from 5 minutes, else the second (a
    two-year run is plotted in years, 360 days in days, 3000 s in minutes, 200 s in seconds).  Any
    key of `TIME_UNITS` forces that unit.
    """
    if unit != "auto":
        if unit not in TIME_UNITS:
            raise ConfigError(f"time_unit must be 'auto' or one of {', '.join(TIME_UNITS)}, got {unit!r}")
        return unit, TIME_UNITS[unit]
    name = "s"
    for n, least in _LEAST_SPAN.items():
        if float(t_end) >= least * TIME_UNITS[n]:
            name = n
    return name, TIME_UNITS[name]


__all__ = ["TIME_UNITS", "pick_time_unit"]
