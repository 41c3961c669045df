"""The paper's three figures of Section V (the repository's Figs. 2-4), drawn in its layout from
a saved run of the USV confrontation, as PDF files one IEEE column (3.5 in) wide.

Run from the repository root:
  jaxne run usv-monotone --out results                   # or usv-paper; any --t1
  python docs/figures/paper_figures.py results/usv-monotone [--out DIR] [--format pdf|png|svg]

It writes DIR/paper_fig2_graphs.pdf ((a) the red swarm's graph, (b) the blue swarm's, (c) the
digraph of all twelve), DIR/paper_fig3_results.pdf ((a) positions in km, (b) headings) and
DIR/paper_fig4_multipliers.pdf ((a) local, (b) coupling multipliers, over cost_scale), the same
as `jaxne plot RUN --paper`, and the run's other figures in the paper style beside them
(`jaxne plot RUN --style paper`). Nothing is simulated: the figures read trajectory.nc and
summary.json (its scene, and the resolved scenario's [graphs] table).
"""

import argparse
import pathlib

import matplotlib

matplotlib.use("Agg")

from jaxne.figures import replot  # noqa: E402


def main(run, out=None, fmt: str = "pdf") -> list[str]:
    """Draw the paper's figures and the run's own in the paper style into ``out``."""
    out = pathlib.Path(out or run)
    files = replot(run, out, paper=True, format=fmt)
    files += replot(run, out, style="paper", format=fmt)
    print(f"wrote {len(files)} figures to {out}: " + ", ".join(files))
    return files


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", help="a folder jaxne run wrote for usv-paper or usv-monotone")
    ap.add_argument("--out", default=None, help="where to write (default: the run's folder)")
    ap.add_argument("--format", default="pdf", choices=("pdf", "png", "svg"))
    args = ap.parse_args()
    main(args.run, args.out, args.format)
