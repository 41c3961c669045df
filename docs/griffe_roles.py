"""A Griffe extension for the API reference: jaxne's docstrings use Sphinx roles
(``:class:`jaxne.Problem```, ``:func:`~jaxne.rollout```); mkdocstrings renders Markdown, so each
role becomes a link to that name's entry when the reference documents it (an autorefs link,
which ``mkdocs build --strict`` checks), and plain code otherwise."""

from __future__ import annotations

import re

import griffe

ROLE = re.compile(r":(?:py:)?(?:class|func|meth|mod|data|attr|exc|obj|const):`~?([^`<>]+?)`")


def rewrite(text: str, known: set[str]) -> str:
    """``text`` with every Sphinx role as an autorefs link (known targets) or code."""
    def one(m):
        target = m.group(1).strip().removesuffix("()")
        return f"[`{target}`][{target}]" if target in known else f"`{target}`"
    return ROLE.sub(one, text)


class SphinxRoles(griffe.Extension):
    """Rewrites the roles of every docstring of the package once it is loaded."""

    def __init__(self, known: list[str] | None = None):
        super().__init__()
        if known is None:
            import gen_reference  # docs/, on the path when mkdocs loads docs/hooks.py

            known = gen_reference.known_identifiers()
        self.known = set(known)

    def on_package(self, *, pkg, **kwargs) -> None:
        seen = set()

        def walk(obj):
            if obj.is_alias or id(obj) in seen:
                return
            seen.add(id(obj))
            if obj.docstring is not None:
                obj.docstring.value = rewrite(obj.docstring.value, self.known)
            for member in obj.members.values():
                walk(member)

        walk(pkg)
