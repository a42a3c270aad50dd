"""Failure bits and what a failed run returns: each bit alone gives its own cause and fix, per
integrator (the implicit step has no stability limit: its messages never point to stable_dt), and
with throw=False a failed run's outputs are NaN from the failure on."""

import numpy as np
import pytest

import jmpm
from jmpm.integrators import status as st


@pytest.mark.parametrize("integrator", ["explicit", "implicit"])
@pytest.mark.parametrize("bit", list(st.Status))
def test_each_bit_alone_names_its_own_cause(integrator, bit):
    text = jmpm.describe_status(int(bit), integrator)
    others = [st.describe(int(b), integrator) for b in st.Status if b != bit]
    assert text and text not in others  # one cause per bit, not the list of all of them
    two = st.describe(int(bit) | int(st.Status.LEFT_GRID if bit != st.Status.LEFT_GRID else st.Status.NAN), integrator)
    assert text in two and len(two) > len(text)  # two bits: both causes
    if integrator == "implicit":
        assert "stable_dt" not in text


def test_the_implicit_messages_say_what_helps_there():
    for bit in (st.NAN, st.NEGATIVE_VOLUME, st.NEWTON_NOT_CONVERGED):
        text = jmpm.describe_status(bit, "implicit")
        assert "smaller steps" in text and "points per cell" in text and "finer cells" in text
    assert "stable_dt" in jmpm.describe_status(st.NAN, "explicit")
    # bits the implicit step never sets are named as such, not explained with the explicit scheme's fixes
    assert "not set by this integrator" in jmpm.describe_status(st.C_NOT_POSITIVE, "implicit")
    assert "not set by this integrator" in jmpm.describe_status(st.NEWTON_NOT_CONVERGED, "explicit")


def test_raise_on_status_names_the_integrators_causes():
    with pytest.raises(jmpm.SimulationError) as e:
        jmpm.raise_on_status(st.NEWTON_NOT_CONVERGED | st.NEGATIVE_VOLUME, 0.5, integrator="implicit")
    msg = str(e.value)
    assert "Newton residual" in msg and "Newton iteration did not converge" in msg and "volume" in msg
    assert "stable_dt" not in msg and "CG" not in msg
    with pytest.raises(jmpm.SimulationError, match="stable_dt"):
        jmpm.raise_on_status(st.NAN, integrator=jmpm.Explicit())
    jmpm.raise_on_status(0, integrator="implicit")  # nothing set: nothing raised


def test_a_failed_run_returns_nan_after_the_failure():
    """An explicit run at 3x its stability limit (check_stability=False) blows up: with throw=False its
    settlements, pressures and fields are NaN from the failing frame on, finite before it."""
    base = jmpm.scenes.seed_column(t_end=5.0, output_interval=0.5, output=jmpm.OutputOptions(save_fields=True))
    scene = base.replace(dt=0.5 / round(0.5 / (3.0 * jmpm.critical_dt(base))))
    r = jmpm.simulate(jmpm.Params(), scene, throw=False, check_stability=False)
    assert int(r.status) & st.NAN
    s = np.asarray(r.settlements)[:, 0]
    bad = ~np.isfinite(s)
    assert not bad[0] and bad[-1]
    first = int(np.argmax(bad))
    assert np.all(bad[first:])  # no frozen or recovered value after the failure
    for a in (np.asarray(r.pore_pressure), np.asarray(r.fields["u"]), np.asarray(r.fields["sigma"])):
        assert np.all(np.isnan(a[first:])) and np.all(np.isfinite(a[:first]))
    with pytest.raises(jmpm.SimulationError, match="stable_dt"):
        r.raise_if_failed()
