"""An MkDocs hook: links from a page to files outside ``docs/`` become repository paths.

``docs/RESULTS.md`` and ``docs/MODEL.md`` link the committed data, e.g.
``[`results/ao-budget/swarm20/`](../results/ao-budget/swarm20/)``. Read in the repository
(GitHub, an editor) such a link opens the folder; on the site it would be a dead link, since
the site holds ``docs/`` only. Before rendering, this hook rewrites each Markdown link whose
target climbs out of ``docs/`` into its text followed by the repository path, e.g.
``results/ao-budget/swarm20/`` (in the repository), so the site names the folder to open in a
clone instead of linking nowhere. Links inside ``docs/`` are left to MkDocs' own checks.

Named in ``mkdocs.yml`` (``hooks:``); nothing here fetches anything.
"""

from __future__ import annotations

import posixpath
import re
from typing import Any

__all__ = ["on_page_markdown", "rewrite_outside_links"]

_LINK = re.compile(r"(?<!!)\[(?P<text>[^\]\n]+)\]\((?P<target>[^)\s]+)\)")


def rewrite_outside_links(markdown: str, page_path: str) -> str:
    """``markdown`` with every link that leaves ``docs/`` replaced by its text and the target's
    repository path.

    :param markdown: the page's Markdown source.
    :param page_path: the page's path inside ``docs/`` (``RESULTS.md``, ``reference/env.md``).
    """
    page_dir = posixpath.dirname(page_path)

    def repl(m: re.Match[str]) -> str:
        target = m.group("target")
        if "://" in target or target.startswith(("#", "mailto:", "/")):
            return m.group(0)
        path = posixpath.normpath(posixpath.join("docs", page_dir, target.split("#", 1)[0]))
        if path == "docs" or path.startswith("docs/"):
            return m.group(0)
        if path.startswith(".."):
            return m.group(0)  # outside the repository: leave it to MkDocs' checks
        if target.endswith("/") and not path.endswith("/"):
            path += "/"
        text = m.group("text")
        if text.strip("`") == path:
            return f"{text} (in the repository)"
        return f"{text} (`{path}` in the repository)"

    return _LINK.sub(repl, markdown)


def on_page_markdown(markdown: str, page: Any, **kwargs: Any) -> str:
    """MkDocs' hook: the page's links that leave ``docs/`` rewritten
    (:func:`rewrite_outside_links`)."""
    del kwargs
    return rewrite_outside_links(markdown, page.file.src_uri)
