"""The documentation site's sources stay consistent: every page is in the navigation, every module of
the layer subpackages has its API entry, and no user-facing file narrates the project's history.

The site itself is built with warnings as errors by `.ci/run` (``mkdocs build --strict``) and by the
slow test here; the other checks are the fast part.  All are skipped where the ``docs`` extra
(mkdocs) is not installed.
"""

import os
import pathlib
import re
import subprocess
import sys

import pytest

pytest.importorskip("mkdocs")
yaml = pytest.importorskip("yaml")  # installed with mkdocs

ROOT = pathlib.Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"
SRC = ROOT / "src" / "jmpm"
LAYERS = ("problem", "laws", "boundary", "kernels", "solvers", "integrators", "run", "analysis", "io", "fem")
PAGE_SUFFIXES = (".md", ".ipynb")
# the word the history of the project's development is told with; spelt in two parts so that this
# file does not contain it
HISTORY_WORD = "sess" + "ion"
CHECKED = ("README.md", "docs", "src", "tests", "examples", "notebooks")
# uses of the word that are an API's name, not history: pytest's widest fixture scope
API_USES = re.compile(r"""scope\s*=\s*["']""" + HISTORY_WORD + r"""["']""")


def _nav_pages(node) -> list[str]:
    """Every page path in a mkdocs ``nav`` value (nested lists of strings and {title: value} maps)."""
    if isinstance(node, str):
        return [node]
    if isinstance(node, list):
        return [p for item in node for p in _nav_pages(item)]
    if isinstance(node, dict):
        return [p for value in node.values() for p in _nav_pages(value)]
    return []


def _config() -> dict:
    return yaml.safe_load((ROOT / "mkdocs.yml").read_text(encoding="utf-8"))


def test_every_page_is_in_the_nav():
    nav = set(_nav_pages(_config()["nav"]))
    pages = {p.relative_to(DOCS).as_posix() for p in DOCS.rglob("*") if p.suffix in PAGE_SUFFIXES}
    assert pages - nav == set(), f"pages not in mkdocs.yml's nav: {sorted(pages - nav)}"
    assert nav - pages == set(), f"nav entries without a page: {sorted(nav - pages)}"


def test_every_layer_module_has_an_api_entry():
    for layer in LAYERS:
        modules = sorted(p.stem for p in (SRC / layer).glob("*.py") if p.stem != "__init__")
        page = (DOCS / "api" / f"{layer}.md").read_text(encoding="utf-8")
        entries = set(re.findall(rf"^::: jmpm\.{layer}\.(\w+)\s*$", page, flags=re.M))
        missing = [m for m in modules if m not in entries]
        assert not missing, f"docs/api/{layer}.md has no '::: jmpm.{layer}.<module>' entry for {missing}"
        gone = sorted(entries - set(modules))
        assert not gone, f"docs/api/{layer}.md documents modules that do not exist: {gone}"


def _text_files():
    """(path, text) of every text file under the checked paths (binary files and caches skipped)."""
    for name in CHECKED:
        top = ROOT / name
        paths = [top] if top.is_file() else sorted(p for p in top.rglob("*") if p.is_file())
        for path in paths:
            if "__pycache__" in path.parts or ".ipynb_checkpoints" in path.parts:
                continue
            data = path.read_bytes()
            if b"\0" in data:  # binary (the stored HDF5 references)
                continue
            yield path, data.decode("utf-8", errors="replace")


def test_no_file_narrates_the_development_history():
    found = []
    for path, text in _text_files():
        for i, line in enumerate(text.splitlines(), 1):
            if HISTORY_WORD in API_USES.sub("", line).lower():
                found.append(f"{path.relative_to(ROOT)}:{i}: {line.strip()[:120]}")
    assert not found, "the word '" + HISTORY_WORD + "' in:\n" + "\n".join(found)


@pytest.mark.slow  # CI builds the site in .ci/run
def test_the_site_builds_with_warnings_as_errors(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"), NO_MKDOCS_2_WARNING="1")
    run = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-d", str(tmp_path / "site")],
                         cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    assert (tmp_path / "site" / "index.html").is_file()
