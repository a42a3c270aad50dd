"""Shared by the generated reports (`verification_report.py`, `report.py`): the stamp of the machine,
date and commit, and Markdown tables."""

import datetime
import os
import platform
import subprocess

import jax

import jmpm

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def stamp() -> str:
    """Machine, date and commit of this report."""
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True,
                                check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=ROOT, capture_output=True,
                               text=True).stdout.strip()
        commit += " (with uncommitted changes)" if dirty else ""
    except (OSError, subprocess.CalledProcessError):
        commit = "unknown"
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            cpu = next((ln.split(":", 1)[1].strip() for ln in fh if ln.startswith("model name")), cpu)
    except OSError:
        pass
    date = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    threads = os.environ.get("OMP_NUM_THREADS", "all")
    return (f"{cpu}, {os.cpu_count()} logical CPUs (threads: {threads}), {platform.system()} {platform.release()}; "
            f"Python {platform.python_version()}, JAX {jax.__version__}, jmpm {jmpm.__version__}; {date}; commit {commit}")


def table(header, rows) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)
