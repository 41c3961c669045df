"""Regenerate the README's gallery: `jaxne run usv-monotone` at a small figure resolution.

Run from the repository root:  python docs/make_gallery.py [--t1 600] [--out docs/gallery]
It runs what `jaxne run usv-monotone` runs (about 45 s on 2 cores), writing into the folder
given, with figures saved at 60 dpi so that the committed PNGs stay small (its trajectory.nc
is git-ignored).
"""

import argparse
import pathlib

import jaxne
from jaxne import plots
from jaxne.run import run_scenario


def main(out: pathlib.Path, t1=None, dpi: int = 60):
    plots.DPI = dpi
    summary = run_scenario(jaxne.scenarios.load("usv-monotone"), t1=t1, out=out)
    sizes = {f: (out / f).stat().st_size for f in summary["figures"]}
    print("gallery:", {f: f"{b / 1024:.0f} KiB" for f, b in sizes.items()})
    return summary


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=pathlib.Path, default=pathlib.Path("docs/gallery"))
    ap.add_argument("--t1", type=float, default=None)
    args = ap.parse_args()
    main(args.out, args.t1)
