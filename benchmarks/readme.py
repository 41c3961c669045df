"""Writing a generated block where it lives: the one helper every ``--readme`` uses.

The benchmark tables live on the docs site's pages (docs/benchmarks.md: ``results.md``, ``gpu``,
``oracle``, ``sign-solvers``, ``realism-sweep``; docs/architecture.md: ``sign-solvers``;
docs/explanation/limits.md: ``robustness``), between ``<!-- MARK -->`` and ``<!-- /MARK -->``
lines. ``update_readme(README, table, mark)`` writes the table into every docs page that holds
the mark, and into README.md too if it holds it (it holds none of them today)."""

from __future__ import annotations

import pathlib

__all__ = ["DOCS", "README", "update_readme"]

README = pathlib.Path(__file__).resolve().parents[1] / "README.md"
#: The docs site's pages (docs/*.md): a page holding a README block's marks shows the same table.
DOCS = README.parent / "docs"


def update_readme(path, table: str, mark: str = "results.md") -> None:
    """Put ``table`` between the ``<!-- MARK -->`` and ``<!-- /MARK -->`` lines of ``path`` (the
    marks stay; what was between them goes).

    For the repository's README (``path`` is :data:`README`) the block is written into every
    docs page that holds the same marks (where the tables live), and into the README only if
    it holds them. Any other ``path`` (a test's file) is the only one written. Raises
    ``ValueError`` when no file has the marks."""
    targets = [pathlib.Path(path)]
    if targets[0].resolve() == README:
        targets += sorted(DOCS.rglob("*.md"))
    if not [p for p in targets if _write_block(p, table, mark)]:
        raise ValueError(f"no <!-- {mark} --> ... <!-- /{mark} --> marks in {path}"
                         + (" or docs/*.md" if len(targets) > 1 else ""))


def _write_block(path: pathlib.Path, table: str, mark: str) -> bool:
    if not path.is_file():
        return False
    text = path.read_text()
    start, end = f"<!-- {mark} -->\n", f"<!-- /{mark} -->"
    if start not in text or end not in text.split(start, 1)[1]:
        return False
    a = text.index(start) + len(start)
    b = text.index(end, a)
    path.write_text(text[:a] + table + "\n" + text[b:])
    return True
