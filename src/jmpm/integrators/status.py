"""The failure bits of a run (`State.status`, 0: fine) and, per integrator, what each means and
what to change.  Nothing is raised inside a step: the bits are set there and read after the run
(`jmpm.run.engine.raise_on_status`)."""

from __future__ import annotations

import enum

import jax.numpy as jnp


class Status(enum.IntFlag):
    """Failure bits of `State.status` (0: fine); `messages` says what the user should change."""

    NAN = 1
    CG_NOT_CONVERGED = 2
    NEGATIVE_VOLUME = 4
    LEFT_GRID = 8
    C_NOT_POSITIVE = 16
    NEWTON_NOT_CONVERGED = 32


NAN, CG_NOT_CONVERGED, NEGATIVE_VOLUME, LEFT_GRID, C_NOT_POSITIVE, NEWTON_NOT_CONVERGED = (int(b) for b in Status)

_LEFT = ("material points or tracers left the grid: enlarge the grid or check the loads and boundary "
         "conditions")

EXPLICIT_MESSAGES = {
    NAN: "the solution became NaN or infinite: the step is unstable (reduce dt to jmpm.stable_dt(scene) or below, "
         "or use dt='auto')",
    CG_NOT_CONVERGED: "the pressure solve (CG) did not converge: raise CG.maxiter or CG.tol, or reduce dt",
    NEGATIVE_VOLUME: "a material point's volume became zero or negative: the motion is unstable or too "
                     "large for the grid (reduce dt or refine the grid)",
    LEFT_GRID: _LEFT + " (an unstable step also does this: reduce dt)",
    C_NOT_POSITIVE: "gamma*dt - k/g <= 0: the pressure system is not positive definite; increase dt "
                    "above k/(g*gamma) or lower the permeability",
}

# The implicit step has no stability limit: what helps there is resolving the motion better in time
# and in space.  (It solves no CG system and has no gamma*dt - k/g condition.)
IMPLICIT_MESSAGES = {
    NAN: "the implicit step's solution became NaN or infinite: take smaller steps (a smaller dt, or a higher "
         "Implicit.steps_per_consolidation_time with dt='auto'), more points per cell or finer cells",
    NEGATIVE_VOLUME: "a material point's volume became zero or negative in an implicit step: take smaller steps, "
                     "more points per cell (points_per_cell >= 2) or finer cells",
    LEFT_GRID: _LEFT,
    NEWTON_NOT_CONVERGED: "the implicit step's Newton iteration did not converge: take smaller steps (or raise "
                          "Newton.maxiter / Newton.tol), more points per cell or finer cells; or the loads exceed "
                          "what the soil can carry (a force-controlled footing or a surface load beyond the bearing "
                          "capacity has no quasi-static equilibrium: use displacement control to follow the failure)",
}


def step_status(status, u_p, p_E, det_F, outside, solver_bits=0):
    """`status` (int32) with a step's failure bits set, for either integrator: NaN or inf in the
    displacements or cell pressures, a point's volume ratio det F <= 0, points or tracers off the
    grid (`outside`: a bool), and the bits of the step's own solver (`solver_bits`: the explicit
    step's CG_NOT_CONVERGED and C_NOT_POSITIVE; Newton's bit is set by the implicit step)."""
    status |= jnp.where(jnp.isfinite(jnp.sum(u_p) + jnp.sum(p_E)), 0, NAN)
    status |= solver_bits
    status |= jnp.where(jnp.all(det_F > 0), 0, NEGATIVE_VOLUME)
    status |= jnp.where(outside, LEFT_GRID, 0)
    return status


def messages(integrator="explicit") -> dict:
    """{bit: what it means and what to change} for the integrator (a kind, "explicit" or
    "implicit", or a `jmpm.Explicit` / `jmpm.Implicit`)."""
    kind = integrator if isinstance(integrator, str) else integrator.kind
    return IMPLICIT_MESSAGES if kind == "implicit" else EXPLICIT_MESSAGES


def describe(status: int, integrator="explicit") -> str:
    """The failure bits set in `status`, each with its cause and fix for the integrator; a bit the
    integrator does not set is named as such."""
    table = messages(integrator)
    out = []
    for bit in Status:
        if status & bit:
            out.append(table.get(int(bit), f"status bit {bit.name} (not set by this integrator)"))
    return "; ".join(out)


__all__ = ["Status", "NAN", "CG_NOT_CONVERGED", "NEGATIVE_VOLUME", "LEFT_GRID", "C_NOT_POSITIVE",
           "NEWTON_NOT_CONVERGED", "EXPLICIT_MESSAGES", "IMPLICIT_MESSAGES", "messages", "describe", "step_status"]
