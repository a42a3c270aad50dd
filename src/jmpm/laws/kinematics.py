"""Constitutive law of the soil skeleton: linear elastic, plane strain, in rate form.

Stress is tension-positive and stored per particle as ``(xx, yy, xy, zz)`` [kPa]; strain is the
small-strain (tensor) increment of one step.  Large rotations are handled with the Jaumann
correction, so a rigidly rotating body keeps its stress invariants.
"""

from __future__ import annotations

import jax.numpy as jnp

from jmpm.kernels.fusion import matrix_parts, parts


def lame(E, nu):
    """Lame constants (lambda, mu) [kPa] from Young's modulus E [kPa] and Poisson's ratio nu."""
    lam = E * nu / ((1 + nu) * (1 - 2 * nu))
    mu = E / (2 * (1 + nu))
    return lam, mu


def constrained_modulus(E, nu):
    """Oedometric (P-wave) modulus M = lambda + 2 mu = E (1 - nu) / ((1 + nu)(1 - 2 nu)) [kPa]; the
    one definition in the package (floats or arrays)."""
    return E * (1 - nu) / ((1 + nu) * (1 - 2 * nu))


def current_porosity(n0, vol0, vol):
    """Porosity of a volume of soil whose grains are incompressible: n = 1 - (1 - n0) V0 / V [-]
    (the grains keep their volume (1 - n0) V0; the pores take the rest)."""
    return 1.0 - (1.0 - n0) * vol0 / vol


def elastic_increment(E, nu, grad_du):
    """Effective-stress increment of one particle from its displacement gradient increment.

    Args:
        E: Young's modulus [kPa].  nu: Poisson's ratio.
        grad_du: (2, 2) increment of the displacement gradient, d(du_i)/dx_j [-].

    Returns:
        (4,) increment (xx, yy, xy, zz) [kPa] (plane strain: zero out-of-plane strain).
    """
    lam, mu = lame(E, nu)
    exx, g01, g10, eyy = matrix_parts(grad_du)
    tr = exx + eyy
    zero = jnp.zeros_like(tr)
    # lam and mu once each (in reverse mode each product with them is a sum over the points)
    return lam * jnp.stack([tr, tr, zero, tr]) + 2 * mu * jnp.stack([exx, eyy, 0.5 * (g01 + g10), zero])


def midpoint_gradient(grad_du):
    """The displacement-increment gradient taken on the mid-step configuration, (..., 2, 2):
    d(du)/dx^{n+1/2} = G (I + G/2)^-1 with G = d(du)/dx^n (Hughes and Winget 1980).  In one
    dimension its increments du/(l + du/2) add up to ln(l_end / l_start) to third order per step,
    where du/l alone drifts by (du/l)^2/2 per step."""
    g00, g01, g10, g11 = matrix_parts(grad_du)
    a, b, c, d = 1 + 0.5 * g00, 0.5 * g01, 0.5 * g10, 1 + 0.5 * g11
    det = a * d - b * c
    inv = jnp.stack([jnp.stack([d, -b], -1), jnp.stack([-c, a], -1)], -2) / det[..., None, None]
    return matmul2(grad_du, inv)


def matmul2(a, b):
    """Batched 2 x 2 matrix product (..., 2, 2) x (..., 2, 2), written out: elementwise, so it fuses
    with its neighbours (a batched dot of 2 x 2 blocks is a kernel launch of its own)."""
    a00, a01, a10, a11 = matrix_parts(a)
    b00, b01, b10, b11 = matrix_parts(b)
    return jnp.stack([jnp.stack([a00 * b00 + a01 * b10, a00 * b01 + a01 * b11], -1),
                      jnp.stack([a10 * b00 + a11 * b10, a10 * b01 + a11 * b11], -1)], -2)


def jaumann_rotation(sigma, grad_du):
    """Objective correction W sigma - sigma W for the spin increment W of one step; (4,) -> (4,)."""
    _, g01, g10, _ = matrix_parts(grad_du)
    omega = 0.5 * (g01 - g10)
    sxx, syy, sxy, _ = parts(sigma)
    return jnp.stack([2 * omega * sxy, -2 * omega * sxy, omega * (syy - sxx), jnp.zeros_like(omega)])


def as_tensor(sigma):
    """(..., 4) stored stress -> (..., 2, 2) in-plane tensor."""
    sxx, syy, sxy, _ = parts(sigma)
    return jnp.stack([jnp.stack([sxx, sxy], -1), jnp.stack([sxy, syy], -1)], -2)
