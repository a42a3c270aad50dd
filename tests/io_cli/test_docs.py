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


# ----------------------------------------------------------------------------------------------
# The generated reference pages (mkdocs_hooks.py): the scene-file keys and the command line
# ----------------------------------------------------------------------------------------------

UNKNOWN = "zz_not_a_key"
ARRAY_ITEMS = {"bodies": {"rectangle": [0.0, 0.0, 4.0, 2.0]}, "loads": {"x0": 0.0, "x1": 1.0, "step": {"q": 1.0}},
               "gauges": {"x0": 0.0}, "footings": {"x0": 0.0, "x1": 1.0},
               "rigid_bodies": {"polygon": [[0.0, 2.0], [1.0, 2.0], [1.0, 3.0]], "velocity": [0.0, 0.0]},
               "stages": {"start": 0.0, "duration": 1.0}}
TIME_FUNCTIONS = ("step", "ramp", "table")


def _hooks():
    """The docs build's hook module, loaded from its file (it is not part of the package)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("mkdocs_hooks", ROOT / "mkdocs_hooks.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _probe(table: str, kind: str, rows) -> dict:
    """A valid scene's dict with an unknown key in `table` read as component `kind` (the kinds of
    the enclosing component tables taken from the rows of the keys that lead to it)."""
    data = {"grid": {"cell_size": 1.0, "shape": [4, 4]}, "bodies": [dict(ARRAY_ITEMS["bodies"])]}
    node = data
    segments = table.split(".") if table else []
    kind_of = {(r.table, r.key): r.kind for r in rows}
    for depth, seg in enumerate(segments):
        parent = ".".join(segments[:depth])
        if depth == 0 and seg in ARRAY_ITEMS:
            node = data[seg][0] if seg in data else data.setdefault(seg, [dict(ARRAY_ITEMS[seg])])[0]
            continue
        if seg in TIME_FUNCTIONS:  # exactly one time function in a load or footing
            for other in TIME_FUNCTIONS:
                node.pop(other, None)
        if depth > 0 and segments[0] not in ARRAY_ITEMS and kind_of.get((parent, seg)):
            node["kind"] = kind_of[(parent, seg)]
        node = node.setdefault(seg, {})
    if kind:
        node["kind"] = kind
    node[UNKNOWN] = 1.0
    return data


def _accepted(table: str, kind: str, rows) -> set:
    """The keys the loader accepts in `table` (as component `kind`), read from its refusal of an
    unknown key, which lists them ("expected one of ..."); a component's table also takes kind."""
    from jmpm.problem.scene import ConfigError
    from jmpm.problem.scenefile import scene_from_dict

    with pytest.raises(ConfigError, match=UNKNOWN) as refused:
        scene_from_dict(_probe(table, kind, rows))
    listed = re.search(r"expected (?:one of )?(.*)$", str(refused.value)).group(1)
    return set(listed.split(", ")) | ({"kind"} if kind else set())


def _schema_gaps(rows) -> list[str]:
    """Each (table, kind) of `rows` whose keys differ from what the loader accepts there."""
    groups = {}
    for r in rows:
        groups.setdefault((r.table, r.kind), set()).add(r.key)
    gaps = []
    for (table, kind), keys in groups.items():
        accepted = _accepted(table, kind, rows)
        if accepted != keys:
            gaps.append(f"[{table}] {kind}: not in the schema {sorted(accepted - keys)}, "
                        f"not accepted {sorted(keys - accepted)}")
    return gaps


def test_the_scene_file_schema_lists_every_key_the_loader_accepts():
    from jmpm.problem.scenefile import schema

    rows = schema()
    assert _schema_gaps(rows) == []
    tables = {r.table for r in rows}
    for expected in ("", "grid", "bodies", "bodies.material", "material", "walls", "drainage", "loads", "loads.ramp",
                     "gauges", "footings", "footings.table", "rigid_bodies", "integrator", "integrator.newton",
                     "integrator.newton.linear", "integrator.newton.linear.preconditioner", "integrator.steps",
                     "pressure_solver", "pressure_solver.preconditioner", "adjoint", "output"):
        assert expected in tables
    assert all(r.type and r.meaning for r in rows), [r for r in rows if not (r.type and r.meaning)]
    material = {r.key: r for r in rows if r.table == "material"}
    assert material["nu"].bounds == "in [0, 0.5)" and material["E"].meaning.startswith("Young's modulus [kPa]")
    implicit = {r.key: r for r in rows if r.table == "integrator" and r.kind == "implicit"}
    assert implicit["scheme"].default == '"bdf2"' and implicit["pressure_jump"].default == "0.1"


def test_a_key_the_schema_leaves_out_is_found(monkeypatch):
    from jmpm.problem import scenefile

    rows = scenefile.schema()
    dropped = [r for r in rows if not (r.table == "integrator" and r.kind == "implicit" and r.key == "scheme")]
    assert any("[integrator] implicit: not in the schema ['scheme']" in g for g in _schema_gaps(dropped))
    monkeypatch.setitem(scenefile._GRID, "spacing", (float, "m"))  # a key the loader takes, the old rows lack
    gaps = _schema_gaps(rows)
    assert any("[grid] : not in the schema ['spacing']" in g for g in gaps), gaps
    assert _schema_gaps(scenefile.schema()) == []  # the schema is built from the loader's tables


def test_the_scene_file_reference_page_shows_every_key():
    from jmpm.problem.scenefile import schema

    page = _hooks().scene_file_reference()
    sections = re.split(r"^### ", page, flags=re.M)[1:]
    for r in schema():
        words = r.table.split(".") if r.table else ["Top level"]
        found = [s for s in sections if all(w in s.splitlines()[0] for w in words)
                 and (not r.kind or f'"{r.kind}"' in s)]
        assert any(f"| `{r.key}` |" in s for s in found), (r.table, r.kind, r.key)
    text = (DOCS / "guide" / "scene-file-reference.md").read_text(encoding="utf-8")
    assert _hooks().SCENE_FILE_MARKER in text


def test_the_cli_reference_page_shows_every_command_and_option():
    import contextlib
    import io

    from jmpm.cli import build_parser

    page = _hooks().cli_reference()
    main = build_parser().format_help()
    commands = re.search(r"\{([a-z,]+)\}", main).group(1).split(",")
    assert len(commands) >= 6
    for command in commands:
        out = io.StringIO()
        with contextlib.redirect_stdout(out), pytest.raises(SystemExit):
            build_parser().parse_args([command, "--help"])
        section = page.split(f"### `jmpm {command}`", 1)[1].split("### ", 1)[0]
        text = out.getvalue()
        options = set(re.findall(r"^  (--[a-z][\w-]*)", text, flags=re.M))  # each option's own line
        positional = text.split("positional arguments:", 1)[1].split("\n\n", 1)[0]
        options |= set(re.findall(r"^  (\w+)", positional, flags=re.M))
        assert options, command
        for option in options:
            assert f"`{option}`" in section, (command, option)
    text = (DOCS / "guide" / "cli.md").read_text(encoding="utf-8")
    assert _hooks().CLI_MARKER in text
    assert _hooks().on_page_markdown(text, None, None, None).count("### `jmpm") == len(commands) + 1


# ----------------------------------------------------------------------------------------------
# The generated reports: verification pages and the performance page (committed outputs of the
# benchmarks/ scripts, which the site includes; the build runs none of them)
# ----------------------------------------------------------------------------------------------

VERIFICATION = DOCS / "verification"


def test_every_verification_page_includes_the_generated_table_and_figure_of_its_case():
    script = (ROOT / "benchmarks" / "verification_report.py").read_text(encoding="utf-8")
    cases = re.findall(r'^@case\("(\w+)"', script, flags=re.M)
    pages = sorted(p.stem for p in VERIFICATION.glob("*.md") if p.stem != "index")
    assert pages and sorted(cases) == pages, (cases, pages)
    index = (VERIFICATION / "index.md").read_text(encoding="utf-8")
    for name in pages:
        page = (VERIFICATION / f"{name}.md").read_text(encoding="utf-8")
        assert f'--8<-- "docs/verification/generated/{name}.txt"' in page, name
        assert f"]({name}.md)" in index, f"verification/index.md has no row for {name}"
        table = (VERIFICATION / "generated" / f"{name}.txt").read_text(encoding="utf-8")
        assert f"(generated/{name}.png)" in table and (VERIFICATION / "generated" / f"{name}.png").is_file(), name
        assert re.search(r"^\|.*\|$", table, flags=re.M), f"generated/{name}.txt holds no table"
        assert f"verification_report.py --cases {name}` in" in table and "commit " in table, "unstamped: " + name


def test_the_performance_page_includes_the_generated_report():
    page = (DOCS / "performance" / "index.md").read_text(encoding="utf-8")
    assert '--8<-- "docs/performance/generated.txt"' in page
    report = (DOCS / "performance" / "generated.txt").read_text(encoding="utf-8")
    assert "benchmarks/report.py" in report and "commit " in report
    for figure in re.findall(r"\]\(([\w./-]+\.png)\)", report):
        assert (DOCS / "performance" / figure).is_file(), figure


def test_the_readme_is_short_and_its_links_lead_to_pages():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    assert len(text.splitlines()) <= 150, "README.md: at most about 150 lines, the rest in docs/"
    links = re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", text)
    assert len(links) >= 10, links  # the feature list links to the documentation
    missing = [ln for ln in links if "://" not in ln and not (ROOT / ln).exists()]
    assert not missing, f"README.md links to files that do not exist: {missing}"
