"""Where the compiled step keeps a value in memory instead of recomputing it.

XLA fuses cheap elementwise producers into their consumers.  When the consumer reads each
element many times (a gather of nodal values for every point's 9 nodes, a point's support read
for each of its nodes, a point's stress for each of its force rows), the producer is recomputed
for every read: on `seed_column` with GIMP that would be most of the step's time.  On the CPU
`jax.lax.optimization_barrier` does not prevent it (the barrier is expanded before fusion), but
the two branches of a conditional are separate computations: `materialise` passes a value
through one, so it is computed once and its consumers read memory.
"""

from __future__ import annotations

import functools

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


def parts(a, axis: int = -1):
    """The slices of ``a`` along a short axis (its components), as one `lax.split`.  Its transpose
    is one concatenation; indexing each component instead transposes into a zero-padded copy per
    component, each a kernel of its own in reverse mode (on strip_footing ~40 kernels of a
    point-sized array per step, from the 2 x 2 algebra of the points)."""
    axis = axis % a.ndim
    return [jnp.squeeze(q, axis) for q in jax.lax.split(a, (1,) * a.shape[axis], axis=axis)]


def matrix_parts(a):
    """The four entries (a00, a01, a10, a11) of (..., 2, 2) matrices (`parts`)."""
    return parts(a.reshape(a.shape[:-2] + (4,)), -1)


@functools.partial(jax.custom_jvp, nondiff_argnums=(1,))
def small_sum(a, axis):
    """The sum of ``a`` over a short axis, or a tuple of adjacent axes summed in row-major order (a
    point's 4 or 9 nodes or pieces, a 2-vector, a point's window), written out as additions: they
    fuse with the producer of ``a``, where a reduction is a kernel of its own (on the CPU an
    XNNPACK reduction: on these short sums about twice the cost of additions fused into their
    producer's loop).  Differentiated as the
    reduction: its transpose is a broadcast, which fuses with its consumer (the additions'
    transpose is a concatenation of copies, a kernel per sum)."""
    if isinstance(axis, tuple):  # adjacent axes: merged into one
        lo = min(ax % a.ndim for ax in axis)
        a = a.reshape(a.shape[:lo] + (-1,) + a.shape[lo + len(axis):])
        axis = lo
    return sum(parts(a, axis))


@small_sum.defjvp
def _small_sum_jvp(axis, primals, tangents):
    (a,), (da,) = primals, tangents
    return small_sum(a, axis), jnp.sum(da, axis=axis)
