"""The command line: run with frames written as they come, info, plot, errors, kill and resume."""

import os
import signal
import subprocess
import sys

import numpy as np
import pytest

from jmpm import io
from jmpm.cli import main

RUN = ["run", "seed_column", "--t-end", "60", "--output-interval", "10", "--chunk", "2"]


def test_run_info_plot_round_trip(tmp_path, capsys):
    out = str(tmp_path / "run.h5")
    assert main(RUN + ["--out", out]) == 0
    run = io.load(out)
    assert run["attrs"]["complete"] and run["attrs"]["frames_done"] == 6
    np.testing.assert_allclose(run["times"], [10, 20, 30, 40, 50, 60])
    assert run["settlements"].shape == (6, 1) and run["pore_pressure"].shape == (6, 10)
    assert np.all(np.diff(run["settlements"][:, 0]) > 0)
    assert main(["info", out]) == 0
    assert "complete: True" in capsys.readouterr().out
    assert main(["plot", out, "--out", str(tmp_path)]) == 0
    for name in ("run_settlement.png", "run_isochrones.png"):
        assert os.path.getsize(tmp_path / name) > 1000


def test_chunked_run_equals_one_simulate_call(tmp_path):
    import jax

    jax.config.update("jax_enable_x64", True)
    import jmpm

    out = str(tmp_path / "run.h5")
    assert main(RUN + ["--out", out]) == 0
    scene = jmpm.scenes.seed_column(t_end=60.0, output_interval=10.0, dt="auto")
    r = jmpm.simulate(jmpm.Params(), scene)
    np.testing.assert_allclose(io.load(out)["settlements"], np.asarray(r.settlements), rtol=1e-12)


def test_errors_exit_nonzero_and_leave_no_complete_file(tmp_path, capsys):
    out = tmp_path / "bad.h5"
    assert main(["run", "seed_column", "--t-end", "20", "--dt", "0.05", "--out", str(out)]) == 2
    assert "stability limit" in capsys.readouterr().err
    assert not io.load(str(out))["attrs"]["complete"]
    assert main(["run", "seed_column", "--t-end", "20", "--E", "-5", "--out", str(tmp_path / "e.h5")]) == 2
    assert "E must be" in capsys.readouterr().err
    with pytest.raises(SystemExit, match="unknown scene"):
        main(["run", "nosuchscene", "--out", str(tmp_path / "x.h5")])
    assert main(["info", str(tmp_path / "missing.h5")]) == 2


def test_killed_run_keeps_its_frames_and_resumes_to_the_same_answer(tmp_path):
    args = ["run", "seed_column", "--t-end", "400", "--output-interval", "10", "--chunk", "1", "--progress"]
    out = str(tmp_path / "killed.h5")
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-m", "jmpm.cli"] + args + ["--out", out], stderr=subprocess.PIPE,
                            env=env)
    buf = b""
    while b"frame 5/" not in buf:
        ch = proc.stderr.read(1)
        if not ch:
            break
        buf += ch
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    partial = io.load(out)
    assert not partial["attrs"]["complete"]
    done = partial["attrs"]["frames_done"]
    assert 5 <= done < 40 and len(partial["times"]) == done
    assert main(["run", "seed_column", "--out", out, "--resume"]) == 0
    resumed = io.load(out)
    assert resumed["attrs"]["complete"] and len(resumed["times"]) == 40
    full = str(tmp_path / "full.h5")
    assert main(args[:-1] + ["--out", full]) == 0
    np.testing.assert_allclose(resumed["settlements"], io.load(full)["settlements"], rtol=1e-12)
    np.testing.assert_allclose(resumed["pore_pressure"], io.load(full)["pore_pressure"], rtol=1e-10, atol=1e-12)
