"""A newcomer's path, end to end: the README's quickstart, run as written but with a short t_end.

The Python snippet and the command lines are read from README.md's code blocks (the ``python``
block under "Quickstart: Python" and the indented block under "Quickstart: command line"), so a
change to the README that these tests do not follow fails here.  The only changes made to them:
a short t_end, the scene files' paths made absolute, and ``.venv/bin/jmpm`` run as this
interpreter's ``python -m jmpm.cli`` (the same entry point, `jmpm.cli.main`).
"""

import json
import os
import pathlib
import re
import shlex
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
README = (ROOT / "README.md").read_text(encoding="utf-8")
SHORT_T_END = 20.0  # s: two output intervals of the quickstart scenes


def _section(title: str) -> str:
    """The text of the README's section ``## title`` (up to the next heading of level 2)."""
    m = re.search(rf"^## {re.escape(title)}\n(.*?)(?=^## |\Z)", README, flags=re.M | re.S)
    assert m, f"README.md has no section '## {title}'"
    return m.group(1)


def _python_snippet() -> str:
    m = re.search(r"^```python\n(.*?)^```", _section("Quickstart: Python"), flags=re.M | re.S)
    assert m, "README.md's Python quickstart has no ```python block"
    return m.group(1)


def _cli_commands() -> list[tuple[list[str], str]]:
    """(arguments after `jmpm`, the comment beside them) of each quickstart command line."""
    out = []
    for line in _section("Quickstart: command line").splitlines():
        if not line.startswith("    ") or "bin/jmpm" not in line:
            continue
        command, _, comment = line.strip().partition("#")
        words = shlex.split(command)
        assert words[0].endswith("bin/jmpm"), line
        out.append((words[1:], comment.strip()))
    assert out, "README.md's command-line quickstart has no `.venv/bin/jmpm ...` line"
    return out


def _environment():
    return dict(os.environ, PYTHONPATH=str(ROOT / "src") + os.pathsep + os.environ.get("PYTHONPATH", ""),
                MPLBACKEND="Agg")


def test_the_python_quickstart_runs_as_written(tmp_path):
    code = _python_snippet()
    code, n = re.subn(r"t_end=[0-9.e+-]+", f"t_end={SHORT_T_END}", code)
    assert n == 1, "the Python quickstart no longer sets t_end in one place: update this test"
    # after the snippet, what it computed, as one line this test reads (the snippet's own prints come first)
    code += ("\nimport json\nprint(json.dumps(dict(t=float(result.times[-1]), s=float(result.settlement[-1]), "
             "p=[float(v) for v in result.pore_pressure[-1]], "
             "theory=float(jax.numpy.ravel(theory.settlement(result.times[-1]))[0]), n_sensors=len(scene.sensors))))\n")
    run = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=_environment(), capture_output=True,
                         text=True, timeout=900)
    assert run.returncode == 0, run.stderr[-3000:]
    printed = run.stdout.strip().split("\n")
    out = json.loads(printed[-1])
    assert out["t"] == SHORT_T_END
    assert 0 < out["s"] and out["theory"] == pytest.approx(out["s"], rel=0.3)
    assert len(out["p"]) == out["n_sensors"] > 0 and max(out["p"]) > 0
    assert float(printed[-2]) != 0.0  # the snippet's last line: d settlement / d k [m per (m/s)]


def test_the_command_line_quickstart_runs_as_written_and_writes_the_files_it_names(tmp_path):
    commands = _cli_commands()
    assert [c[0][0] for c in commands] == ["run", "info", "plot", "export"], commands
    for args, _ in commands:
        args = [str(ROOT / a) if a.startswith("examples/") else a for a in args]
        if args[0] == "run":
            assert "--t-end" in _section("Quickstart: command line")  # the README tells how to run it short
            args += ["--t-end", str(SHORT_T_END)]
        run = subprocess.run([sys.executable, "-m", "jmpm.cli", *args], cwd=tmp_path, env=_environment(),
                             capture_output=True, text=True, timeout=900)
        assert run.returncode == 0, f"jmpm {' '.join(args)}:\n{run.stdout[-2000:]}\n{run.stderr[-3000:]}"
    # the files the README names: the run file, and the ParaView collection to open
    named = set(re.findall(r"\bout/[\w./]+\.\w+", _section("Quickstart: command line")))
    assert {"out/levee.h5", "out/vtk/particles.pvd"} <= named, named
    for path in named:
        assert (tmp_path / path).is_file(), f"the README names {path}, which was not written"
    # `jmpm plot ... --out out/`: "settlement, pressures, deformed body"
    (_, comment), = [c for c in commands if c[0][0] == "plot"]
    pngs = sorted(p.name for p in (tmp_path / "out").glob("*.png"))
    for word, stem in (("settlement", "settlement"), ("pressures", "pressure"), ("deformed body", "deformed")):
        assert word in comment, comment
        assert f"levee_{stem}.png" in pngs, pngs
