"""Writing a generated block into README.md: the one helper every ``--readme`` uses."""

from __future__ import annotations

import pathlib

__all__ = ["README", "update_readme"]

README = pathlib.Path(__file__).resolve().parents[1] / "README.md"


def update_readme(path, table: str, mark: str = "results.md") -> None:
    """Put ``table`` between the README's ``<!-- MARK -->`` and ``<!-- /MARK -->`` lines (the
    marks stay; what was between them goes)."""
    text = pathlib.Path(path).read_text()
    start, end = f"<!-- {mark} -->\n", f"<!-- /{mark} -->"
    a, b = text.index(start) + len(start), text.index(end)
    pathlib.Path(path).write_text(text[:a] + table + "\n" + text[b:])
