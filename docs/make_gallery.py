"""Regenerate the gallery of the README and the docs site: `jaxne run usv-monotone` at a small
figure resolution.

Run from the repository root:  python docs/make_gallery.py [--t1 600] [--out docs/gallery] [--readme]
It runs what `jaxne run usv-monotone` runs (about 45 s on 2 cores), writing into the folder
given, with figures saved at 60 dpi so that the committed PNGs stay small (its trajectory.nc
is git-ignored). ``--readme`` writes the run's numbers between the gallery-numbers marks of
README.md and of every docs page that holds them (docs/getting-started.md,
docs/tutorials/paper-swarm.md).
"""

import argparse
import pathlib

import jaxne
from jaxne.figures import _plots as plots
from jaxne.run import run_scenario

README = pathlib.Path(__file__).resolve().parents[1] / "README.md"
DOCS = README.parent / "docs"
START, END = "<!-- gallery-numbers -->", "<!-- /gallery-numbers -->"


def _short(v: float) -> str:
    return f"{v:.2g}" if v >= 1e-3 else f"{v:.1e}".replace("e-0", "e-")


def sentence(summary: dict) -> str:
    """The sentence on the gallery run, from its summary.json (tests check they agree)."""
    return (f"relative error 1e-2 at t = {summary['time_to_1e-2']:.0f} s, 1e-3 at t = "
            f"{summary['time_to_1e-3']:.0f} s (and below it to the end), "
            f"{_short(summary['final_relative_error'])} at t = {summary['simulated_time_s']:.0f} s, in "
            f"{summary['wall_time_s']:.0f} s of compilation and simulation")


def pages(readme: pathlib.Path = README) -> list[pathlib.Path]:
    """The files that show the gallery's numbers: ``readme`` and, for the repository's README,
    every docs page that holds the gallery-numbers markers."""
    out = [readme]
    if readme.resolve() == README:
        out += [p for p in sorted(DOCS.rglob("*.md")) if START in p.read_text()]
    return out


def write_readme(summary: dict, readme: pathlib.Path = README) -> None:
    """Put :func:`sentence` between every pair of gallery-numbers markers of :func:`pages`."""
    for path in pages(readme):
        parts = path.read_text().split(START)
        for k in range(1, len(parts)):
            parts[k] = sentence(summary) + parts[k][parts[k].index(END):]
        path.write_text(START.join(parts))


def main(out: pathlib.Path, t1=None, dpi: int = 60, readme: bool = False):
    plots.DPI = dpi
    summary = run_scenario(jaxne.scenarios.load("usv-monotone"), t1=t1, out=out)
    sizes = {f: (out / f).stat().st_size for f in summary["figures"]}
    print("gallery:", {f: f"{b / 1024:.0f} KiB" for f, b in sizes.items()})
    if readme:
        write_readme(summary)
    return summary


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=pathlib.Path, default=pathlib.Path("docs/gallery"))
    ap.add_argument("--t1", type=float, default=None)
    ap.add_argument("--readme", action="store_true",
                    help="write the run's numbers into README.md and the docs pages")
    args = ap.parse_args()
    main(args.out, args.t1, readme=args.readme)
