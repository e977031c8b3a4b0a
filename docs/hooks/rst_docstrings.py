"""A griffe extension for the API reference: the reST that this project's docstrings use, as
Markdown that mkdocstrings renders.

The docstrings are reST (SB3's and PettingZoo's convention): Sphinx roles such as
``:class:`~sagin.env.swarm.SwarmEnv``` and simple tables framed by ``=====  =====`` lines (the
environment modules' agent/space/reward tables). mkdocstrings parses the ``:param:`` fields of
the Sphinx style but renders the rest as Markdown, where a role stays literal text and a simple
table collapses into one paragraph. Before rendering, this extension rewrites

* each role into an optional cross-reference to the object's page (plain code when the object
  is not in the reference, e.g. a dependency's), resolved in the docstring's own scope as
  Sphinx does (``~`` keeps the last component as the title, a leading ``.`` is relative to
  the package);
* each simple table into a Markdown table (a row whose first cell is empty continues the row
  above, as in reST).

Named in ``mkdocs.yml`` (``extensions:`` of the python handler); nothing here fetches anything.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterator
from typing import Any

import griffe

__all__ = ["RstDocstrings", "convert", "convert_roles", "convert_tables"]

_ROLE = re.compile(r":(?:mod|class|func|meth|data|attr|exc|obj|const):`([^`]+)`")
_BORDER = re.compile(r"^(\s*)(=+(?: +=+)+)\s*$")

Resolver = Callable[[str], str]
"""Maps a role's target as written (``.map``, ``SwarmEnv.preview``) to a full dotted path."""


def convert_roles(text: str, resolve: Resolver | None = None) -> str:
    """Replace each Sphinx role with an optional autorefs cross-reference to ``resolve(target)``,
    or with a code span when ``resolve`` is None."""

    def repl(m: re.Match[str]) -> str:
        target = " ".join(m.group(1).split())
        if explicit := re.fullmatch(r"(.+?)\s*<(.+)>", target):  # :func:`title <target>`
            title, name = explicit.group(1), explicit.group(2).lstrip("~")
        else:
            name = target.lstrip("~")
            title = name.rsplit(".", 1)[-1] if target.startswith("~") else name.lstrip(".")
        if resolve is None:
            return f"`{title}`"
        return f'<autoref identifier="{resolve(name)}" optional><code>{title}</code></autoref>'

    return _ROLE.sub(repl, text)


def _columns(border: str) -> list[tuple[int, int]]:
    return [(m.start(), m.end()) for m in re.finditer(r"=+", border)]


def _cells(line: str, cols: list[tuple[int, int]]) -> list[str]:
    """The cells of one table line; the last column runs to the end of the line."""
    starts = [start for start, _ in cols]
    stops: list[int | None] = [*starts[1:], None]
    return [line[a:b].strip() for a, b in zip(starts, stops, strict=True)]


def _rows(lines: list[str], cols: list[tuple[int, int]]) -> list[list[str]]:
    rows: list[list[str]] = []
    for raw in lines:
        cells = _cells(raw, cols)
        if rows and not cells[0]:  # a continuation line of the row above
            rows[-1] = [f"{a} {b}".strip() for a, b in zip(rows[-1], cells, strict=True)]
        else:
            rows.append(cells)
    return rows


def _markdown(header: list[str], rows: list[list[str]]) -> list[str]:
    def line(cells: list[str]) -> str:
        return "| " + " | ".join(c.replace("|", r"\|") for c in cells) + " |"

    return [line(header), "| " + " | ".join("---" for _ in header) + " |", *map(line, rows)]


def convert_tables(text: str) -> str:
    """Rewrite every reST simple table of ``text`` as a Markdown table.

    A table starts at a border line and ends at the second border (no header) or the third
    (header rows between the first two) with the same columns, before a blank line.
    """
    lines = text.split("\n")
    out: list[str] = []
    i = 0
    while i < len(lines):
        first = _BORDER.match(lines[i])
        if first is None:
            out.append(lines[i])
            i += 1
            continue
        indent = first.group(1)
        cols = _columns(first.group(2))
        borders = [i]
        j = i + 1
        while j < len(lines) and lines[j].strip() and len(borders) < 3:
            b = _BORDER.match(lines[j])
            if b is not None and b.group(1) == indent and _columns(b.group(2)) == cols:
                borders.append(j)
            j += 1
        if len(borders) < 2:
            out.append(lines[i])
            i += 1
            continue
        body = [ln[len(indent) :] for ln in lines[borders[-2] + 1 : borders[-1]]]
        if len(borders) == 3:
            heads = _rows([ln[len(indent) :] for ln in lines[i + 1 : borders[1]]], cols)
            header = [" ".join(col).strip() for col in zip(*heads, strict=True)]
        else:
            header = [""] * len(cols)
        if out and out[-1].strip():
            out.append("")  # Markdown needs a blank line before a table
        out.extend(indent + row for row in _markdown(header, _rows(body, cols)))
        i = borders[-1] + 1
        if i < len(lines) and lines[i].strip():
            out.append("")
    return "\n".join(out)


def convert(text: str, resolve: Resolver | None = None) -> str:
    """Tables first (a cell's continuation lines joined), then every role."""
    return convert_roles(convert_tables(text), resolve)


def _package_of(obj: griffe.Object) -> str:
    module = obj.module
    return module.path if module.is_init_module else module.path.rpartition(".")[0]


def _resolver(obj: griffe.Object) -> Resolver:
    def resolve(name: str) -> str:
        if name.startswith("."):
            return _package_of(obj) + name
        head, _, rest = name.partition(".")
        try:
            full = obj.resolve(head)
        except (griffe.NameResolutionError, AttributeError, KeyError):
            return name
        return f"{full}.{rest}" if rest else full

    return resolve


def _objects(obj: griffe.Object) -> Iterator[griffe.Object]:
    yield obj
    for member in obj.members.values():
        if not member.is_alias:
            assert isinstance(member, griffe.Object)
            yield from _objects(member)


class RstDocstrings(griffe.Extension):
    """Rewrites every docstring of a loaded package (see the module docstring)."""

    def on_package(self, *, pkg: griffe.Module, **kwargs: Any) -> None:
        for obj in _objects(pkg):
            if obj.docstring is not None:
                obj.docstring.value = convert(obj.docstring.value, _resolver(obj))
