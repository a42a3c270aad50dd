"""Where the compiled step keeps a value in memory instead of recomputing it.

XLA fuses cheap elementwise producers into their consumers.  When the consumer reads each
element many times (a gather of nodal values for every point's 9 nodes, a point's support read
for each of its nodes, a point's stress for each of its force rows), the producer is recomputed
for every read: on `seed_column` with GIMP this was most of the step's time.  On the CPU
`jax.lax.optimization_barrier` does not prevent it (the barrier is expanded before fusion), but
the two branches of a conditional are separate computations: `materialise` passes a value
through one, so it is computed once and its consumers read memory.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def _poisoned(x):
    return jnp.full_like(x, jnp.nan) if jnp.issubdtype(x.dtype, jnp.inexact) else jnp.full_like(x, -1)


def materialise(tree, token):
    """``tree`` unchanged, computed into memory once.

    Args:
        tree: a pytree of arrays.
        token: a traced, non-negative int32 scalar the compiler cannot know (the step counter), so
            the conditional is kept; the other branch (NaN, -1) is never taken.
    """
    return jax.lax.cond(token >= 0, lambda t: t, lambda t: jax.tree.map(_poisoned, t), tree)


def small_sum(a, axis: int):
    """The sum of ``a`` over a short axis (a point's 4 or 9 nodes or pieces, a 2-vector), written
    out as additions: they fuse with the producer of ``a``, where a reduction is a kernel of its
    own (on the CPU an XNNPACK reduction: on a batch of seed_column, 60-90 ns per point for a sum
    of two, measured)."""
    a = jnp.moveaxis(a, axis, 0)
    return sum(a[k] for k in range(a.shape[0]))
