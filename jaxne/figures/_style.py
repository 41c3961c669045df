"""The one style of every figure: size, fonts, colours, file format and resolution.

Two styles (:data:`STYLES`), picked by name (``jaxne plot RUN --style paper``):

- ``"screen"`` (the default, what every release drew): 8 x 4.5 in at 110 dpi (an 880 x 495 PNG),
  10-pt text, titles, the swarm colours red and blue (:data:`SCREEN_COLOURS`);
- ``"paper"``: one IEEE column, 3.5 in wide, 8-pt text everywhere (labels, ticks, legends,
  annotations), mathtext symbols (``$\\psi$``, ``$\\omega_{ij}$``), no titles (the caption says
  it), thin lines, and the Okabe-Ito colours (:data:`PAPER_COLOURS`: told apart under the
  common colour-vision deficiencies and in greyscale by their lightness), saved as PDF.

Any style writes PNG, PDF or SVG (``format``) at any resolution (``dpi``; vector formats embed
their raster parts, if any, at it). Vector files are reproducible: no creation date, a fixed
SVG id salt. Nothing here draws: the figure modules ask it for sizes and colours and call
:func:`save`.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math

import matplotlib.pyplot as plt

from ..errors import fail

__all__ = ["FORMATS", "PAPER_COLOURS", "SCREEN_COLOURS", "STYLES", "Style", "get_style", "save"]

#: The screen style's colours (one per coalition: red and blue for the USV swarms, then three).
SCREEN_COLOURS = ("#be1e2d", "#003366", "#316745", "#d08c00", "#6a3d9a")
#: Okabe and Ito's colour-blind-safe set, the USV's red and blue first (vermillion, blue).
PAPER_COLOURS = ("#D55E00", "#0072B2", "#009E73", "#E69F00", "#CC79A7", "#56B4E9", "#000000")
#: File formats a figure may be written in.
FORMATS = ("png", "pdf", "svg")


@dataclasses.dataclass(frozen=True)
class Style:
    """How figures look (module docstring). ``width`` and ``height`` in inches (the height of a
    one-panel time series; a plane plot picks its own from the aspect of the data), ``font``
    in points, ``dpi`` dots per inch, ``format`` one of :data:`FORMATS`, ``titles``: whether
    figures carry a title, ``math``: mathtext symbols in labels, ``colours`` one per coalition
    (cycled), ``line`` the line width and ``marker`` the marker size (points)."""

    name: str
    width: float
    height: float
    font: float
    dpi: float
    format: str
    titles: bool
    math: bool
    colours: tuple
    line: float
    marker: float

    def colour(self, i: int) -> str:
        """The colour of coalition ``i`` (cycled)."""
        return self.colours[int(i) % len(self.colours)]

    def suffix(self) -> str:
        """The file name suffix, ``".png"`` (or ``".pdf"``, ``".svg"``)."""
        return f".{self.format}"

    def rc(self) -> dict:
        """The matplotlib settings of this style (used as ``plt.rc_context(style.rc())``)."""
        small = self.font if self.name == "paper" else self.font - 2  # legends, annotations
        return {"font.size": self.font, "axes.titlesize": self.font, "axes.labelsize": self.font,
                "xtick.labelsize": self.font, "ytick.labelsize": self.font,
                "legend.fontsize": small, "legend.title_fontsize": small,
                "figure.titlesize": self.font, "lines.linewidth": self.line,
                "lines.markersize": self.marker, "axes.linewidth": 0.6 if self.name == "paper" else 0.8,
                "xtick.major.width": 0.6, "ytick.major.width": 0.6, "xtick.major.size": 3,
                "ytick.major.size": 3, "legend.frameon": self.name != "paper",
                "legend.borderaxespad": 0.3, "legend.handlelength": 1.6,
                "mathtext.fontset": "dejavusans", "pdf.fonttype": 42, "svg.fonttype": "none",
                "svg.hashsalt": "jaxne", "savefig.dpi": self.dpi, "figure.dpi": self.dpi}

    @property
    def small(self) -> float:
        """The size of legends and annotations (the paper style keeps every text at ``font``)."""
        return self.font if self.name == "paper" else self.font - 2


STYLES = {
    "screen": Style("screen", 8.0, 4.5, 10.0, 110.0, "png", True, False, SCREEN_COLOURS, 1.0, 5.0),
    "paper": Style("paper", 3.5, 2.3, 8.0, 300.0, "pdf", False, True, PAPER_COLOURS, 0.8, 3.5),
}


def get_style(style="screen", *, format: str | None = None, dpi: float | None = None) -> Style:
    """The :class:`Style` named ``style`` (or ``style`` itself), with ``format`` and ``dpi``
    replaced when given; a one-line error names ``--style``, ``--format`` or ``--dpi``."""
    if isinstance(style, Style):
        st = style
    elif style in STYLES:
        st = STYLES[style]
    else:
        fail("--style", f"unknown style {style!r}", f"pass one of {sorted(STYLES)}")
    if format is not None:
        if format not in FORMATS:
            fail("--format", f"unknown format {format!r}", f"pass one of {list(FORMATS)}")
        st = dataclasses.replace(st, format=format)
    if dpi is not None:
        if isinstance(dpi, bool) or not isinstance(dpi, (int, float)) or not math.isfinite(dpi) \
                or not 10 <= dpi <= 2400:
            fail("--dpi", f"invalid value {dpi!r}", "pass a resolution from 10 to 2400 dots per inch")
        st = dataclasses.replace(st, dpi=float(dpi))
    return st


@contextlib.contextmanager
def using(style: Style):
    """Matplotlib's settings for ``style`` while figures are made (restored afterwards)."""
    with plt.rc_context(style.rc()):
        yield style


def save(fig, path, style: Style, saver) -> None:
    """Save ``fig`` to ``path`` in ``style``'s format and resolution through ``saver`` (the
    calling module's ``atomic_savefig``, so tests can intercept it), then close it. The page
    is the figure's own size: no tight cropping, so a paper figure is exactly its width."""
    meta = {"pdf": {"CreationDate": None}, "svg": {"Date": None}}.get(style.format)
    kw = {"dpi": style.dpi, "format": style.format}
    if meta:
        kw["metadata"] = meta
    saver(fig, path, **kw)
    plt.close(fig)
