"""XLA's CPU compiler options that jmpm's step is written for: `tune()`, an explicit call.

The step's particle-grid transfers contract each point's window of nodes with its weights as
short sums (`jmpm.kernels.transfer`: ``sum over the 3 x 3 window of S_Ip q_I``), written as reductions so
that their transposes in reverse mode are broadcasts (no slicing and padding per node).  Recent
XLA CPU back ends hand such reductions to the YNNPACK library as kernels of their own instead of
fusing them into the loop that produces their operand; on the step's short, many-point sums that
is several times slower than the fused loop (each kernel reads its operand back from memory), and
it doubles `seed_column`'s forward step.  `tune()` removes reductions from YNNPACK's
fusion types (``--xla_cpu_experimental_ynn_fusion_type=-reduce``) through ``XLA_FLAGS``, which
XLA reads when JAX starts its CPU back end, i.e. at the first computation.  `import jmpm` does
not call it: the command line does, and a Python program calls it after ``import jmpm`` and
before its first computation.

It does so only where it can take effect and be understood:
* the installed jaxlib knows the flag (an unknown flag in XLA_FLAGS aborts the process; the
  flag's name is looked up in jaxlib's shared library, ~15 ms);
* the user's XLA_FLAGS do not already set it;
* JMPM_XLA_TUNING is not "0" (opt out);
* JAX's back ends have not been started yet (after that the flag would be ignored silently:
  then `tuned()` is False and nothing changes).
"""

from __future__ import annotations

import glob
import mmap
import os

FLAG = "--xla_cpu_experimental_ynn_fusion_type=-reduce"
_NAME = b"xla_cpu_experimental_ynn_fusion_type"
_state = {"tuned": False, "why": "not tried"}


def _jaxlib_knows_flag() -> bool:
    try:
        import jaxlib  # only to find its XLA library's file; a jax without jaxlib answers no
    except ImportError:
        return False
    libs = sorted(glob.glob(os.path.join(os.path.dirname(jaxlib.__file__), "*.so")), key=os.path.getsize, reverse=True)
    for path in libs[:2]:  # the flags live in the large XLA library (libjax_common.so)
        try:
            with open(path, "rb") as f, mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as m:
                if m.find(_NAME) >= 0:
                    return True
        except (OSError, ValueError):
            continue
    return False


def _backends_started() -> bool:
    try:
        from jax._src import xla_bridge  # private to jax, and may move: guarded, read only
    except ImportError:  # pragma: no cover - a jax without this module: assume started, change nothing
        return True
    return bool(getattr(xla_bridge, "_backends", {"?": None}))


def tune() -> bool:
    """Add `FLAG` to XLA_FLAGS where it takes effect (module docstring); True if it did."""
    flags = os.environ.get("XLA_FLAGS", "")
    if os.environ.get("JMPM_XLA_TUNING", "1") == "0":
        _state.update(tuned=False, why="JMPM_XLA_TUNING=0")
    elif "ynn_fusion_type" in flags:
        _state.update(tuned=False, why="XLA_FLAGS already sets the YNNPACK fusion types")
    elif _backends_started():
        _state.update(tuned=False, why="JAX's back ends were started before tune() was called")
    elif not _jaxlib_knows_flag():
        _state.update(tuned=False, why="this jaxlib has no YNNPACK fusion flag")
    else:
        os.environ["XLA_FLAGS"] = (flags + " " + FLAG).strip()
        _state.update(tuned=True, why=FLAG)
    return _state["tuned"]


def tuned() -> tuple[bool, str]:
    """Whether `tune` set the flag, and why (not)."""
    return _state["tuned"], _state["why"]
