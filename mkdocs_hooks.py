"""mkdocs hooks of the documentation build (mkdocs.yml, ``hooks:``).

Docstrings write index expressions in plain text, e.g. ``A[o][j, i]``; Markdown reads such a pair of
brackets as a reference link, and mkdocs-autorefs then warns that no object is called ``j, i``, which
fails the strict build.  This hook drops that warning for targets that cannot name a Python object
(anything that is not a dotted identifier); a broken reference to a real dotted name still fails.
"""

from __future__ import annotations

import logging
import re

_UNRESOLVED = re.compile(r"Could not find cross-reference target '(?P<target>[^']*)'")
_DOTTED = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*$")


class _NotAnIdentifier(logging.Filter):
    """Lets through every record except an unresolved cross-reference whose target is not a dotted name."""

    def filter(self, record: logging.LogRecord) -> bool:
        match = _UNRESOLVED.search(record.getMessage())
        return match is None or bool(_DOTTED.match(match.group("target")))


def on_startup(command, dirty) -> None:  # noqa: ARG001 (the mkdocs hook signature)
    logging.getLogger("mkdocs.plugins.mkdocs_autorefs._internal.plugin").addFilter(_NotAnIdentifier())
