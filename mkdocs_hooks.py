"""mkdocs hooks of the documentation build (mkdocs.yml, ``hooks:``).

Docstrings write index expressions in plain text, e.g. ``A[o][j, i]``; Markdown reads such a pair of
brackets as a reference link, and mkdocs-autorefs then warns that no object is called ``j, i``, which
fails the strict build.  This hook drops that warning for targets that cannot name a Python object
(anything that is not a dotted identifier); a broken reference to a real dotted name still fails.

Two reference pages are rendered from the code at build time, so that they follow it: the marker
``<!-- scene-file-reference -->`` becomes the tables of every scene-file key
(`jmpm.problem.scenefile.schema`), ``<!-- cli-reference -->`` the usage and options of ``jmpm`` and
each subcommand (`jmpm.cli.build_parser`).
"""

from __future__ import annotations

import argparse
import logging
import re
import tomllib

_UNRESOLVED = re.compile(r"Could not find cross-reference target '(?P<target>[^']*)'")
_DOTTED = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*$")
SCENE_FILE_MARKER = "<!-- scene-file-reference -->"
CLI_MARKER = "<!-- cli-reference -->"
USAGE_WIDTH = 100  # columns of the usage lines (argparse would take the terminal's)


class _NotAnIdentifier(logging.Filter):
    """Lets through every record except an unresolved cross-reference whose target is not a dotted name."""

    def filter(self, record: logging.LogRecord) -> bool:
        match = _UNRESOLVED.search(record.getMessage())
        return match is None or bool(_DOTTED.match(match.group("target")))


def on_startup(command, dirty) -> None:  # noqa: ARG001 (the mkdocs hook signature)
    logging.getLogger("mkdocs.plugins.mkdocs_autorefs._internal.plugin").addFilter(_NotAnIdentifier())


def on_page_markdown(markdown: str, page, config, files) -> str:  # noqa: ARG001 (the mkdocs hook signature)
    """The page's Markdown with the reference markers replaced by their tables."""
    if SCENE_FILE_MARKER in markdown:
        markdown = markdown.replace(SCENE_FILE_MARKER, scene_file_reference())
    if CLI_MARKER in markdown:
        markdown = markdown.replace(CLI_MARKER, cli_reference())
    return markdown


def _cell(text) -> str:
    """A Markdown table cell: one line, pipes escaped."""
    return " ".join(str(text).split()).replace("|", "\\|")


def _code(text: str) -> str:
    return f"`{text}`" if text else ""


def _value(text: str) -> str:
    """A default: as code where it is a TOML value, as text where it says something else."""
    try:
        tomllib.loads(f"x = {text}")
    except tomllib.TOMLDecodeError:
        return text
    return _code(text)


def _table(header: tuple, rows: list) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "| " + " | ".join("---" for _ in header) + " |"]
    return lines + ["| " + " | ".join(_cell(c) for c in row) + " |" for row in rows]


def _scene_heading(table: str, kind: str, arrays: set, several: bool) -> str:
    """The heading of a table: ``[grid]``, ``[[loads]]``, ``[[loads]] ramp = { ... }``, and the
    component kind where a table has several."""
    if not table:
        return "Top level"
    head, _, rest = table.partition(".")
    if head in arrays and rest and rest not in ("material",):
        text = f"`[[{head}]]` `{rest} = {{ ... }}`"
    elif head in arrays and not rest:
        text = f"`[[{head}]]`"
    else:
        text = f"`[{table}]`"
    return text + (f' with `kind = "{kind}"`' if several else "")


def scene_file_reference() -> str:
    """Markdown: one table per scene-file table (and per component kind), every key of
    `jmpm.problem.scenefile.schema` with its type, meaning, default and bounds."""
    from jmpm.problem.scenefile import schema  # the docs build imports the package only where a page asks

    rows = schema()
    tables = {r.table for r in rows}
    arrays = {r.key for r in rows if not r.table and r.type == "array" and r.key in tables}
    groups: dict[tuple, list] = {}
    for r in rows:
        groups.setdefault((r.table, r.kind), []).append(r)
    kinds_per_table: dict[str, int] = {}
    for table, _ in groups:
        kinds_per_table[table] = kinds_per_table.get(table, 0) + 1
    out = []
    for (table, kind), members in groups.items():
        out += ["", f"### {_scene_heading(table, kind, arrays, kinds_per_table[table] > 1)}", ""]
        out += _table(("Key", "Type", "Meaning", "Default", "Bounds, values"),
                      [(_code(r.key), r.type, r.meaning, _value(r.default), r.bounds)
                       for r in members])
    return "\n".join(out).strip() + "\n"


def _subcommands(parser: argparse.ArgumentParser) -> list[tuple[str, str, argparse.ArgumentParser]]:
    """(name, help, parser) of each subcommand of `parser`."""
    out = []
    for action in parser._actions:  # argparse keeps its actions here (no public accessor)
        if isinstance(action, argparse._SubParsersAction):
            helps = {a.dest: a.help for a in action._choices_actions}
            out += [(name, helps.get(name, ""), sub) for name, sub in action.choices.items()]
    return out


def _usage(parser: argparse.ArgumentParser) -> str:
    formatter = argparse.HelpFormatter(parser.prog, width=USAGE_WIDTH)
    formatter.add_usage(parser.usage, parser._actions, parser._mutually_exclusive_groups)
    return formatter.format_help().strip()


def _option_rows(parser: argparse.ArgumentParser) -> list[tuple]:
    """(flags, metavar, default, help) of each argument of `parser`, help and subcommands left out."""
    rows = []
    for action in parser._actions:
        if isinstance(action, (argparse._HelpAction, argparse._SubParsersAction)):
            continue
        flags = ", ".join(action.option_strings) or action.dest
        if action.nargs == 0:
            metavar = ""
        elif action.choices is not None:
            metavar = "{" + ",".join(str(c) for c in action.choices) + "}"
        else:
            metavar = action.metavar or (action.dest.upper() if action.option_strings else action.dest)
        if action.required and action.option_strings:
            default = "required"
        elif action.nargs == 0 or action.default in (None, argparse.SUPPRESS) or not action.option_strings:
            default = ""
        else:
            default = f"`{action.default}`"
        text = (action.help or "") % {**vars(action), "prog": parser.prog}
        rows.append((f"`{flags}`", _code(metavar), default, text))
    return rows


def cli_reference() -> str:
    """Markdown: the usage of ``jmpm`` and, per subcommand, its usage line and a table of its
    arguments (flags, metavar, default, help), from `jmpm.cli.build_parser`."""
    from jmpm.cli import build_parser  # the docs build imports the package only where a page asks

    parser = build_parser()
    out = ["### `jmpm`", "", parser.description or "", "", "```text", _usage(parser), "```"]
    for name, text, sub in _subcommands(parser):
        out += ["", f"### `jmpm {name}`", "", text or "", "", "```text", _usage(sub), "```", ""]
        out += _table(("Argument", "Value", "Default", "Meaning"), _option_rows(sub))
    return "\n".join(out).strip() + "\n"
