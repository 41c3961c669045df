"""Figures ready for a paper (issue 32): one style module; every figure of a saved run drawn in
``--style paper --format pdf`` is one IEEE column wide with 8-pt text and agent labels that do
not overlap; plant names and units on the axes; nothing USV-specific off the USV scenario; the
animation carries what the still carries; the paper's Figs. 2-4 from a saved run."""

import json
import pathlib
import re

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.text import Text  # noqa: E402

import jaxne  # noqa: E402
from jaxne.cli import main  # noqa: E402
from jaxne.scenarios import load  # noqa: E402

TINY = pathlib.Path(__file__).with_name("data") / "tiny.toml"
GRAPHS = pathlib.Path(jaxne.scenarios.__file__).with_name("usv-paper.toml").read_text()
GRAPHS = "[graphs]" + GRAPHS.split("[graphs]")[1].split("\n[")[0]  # the paper's Fig. 2 table


@pytest.fixture(scope="module")
def saved_run(tmp_path_factory):
    """A saved run of the tiny problem (4 USVs) drawn as the confrontation draws it: a box,
    centres, supply lines, roles, a heading; every agent ends within a few metres of the
    others (the crowded centre of issue 32) and agents 0 and 1 at one point."""
    import equinox as eqx

    pr = load(TINY)
    traj = pr.simulate(t1=0.5, progress=False)
    x_star = np.asarray(jaxne.solve_ne(pr.game).x)
    x = np.array(traj.states.x)
    x[-1, :, :2] = x[-1, :1, :2] + np.array([[0.0, 0.0], [0.0, 0.0], [0.02, 0.01], [-0.01, 0.02]])
    traj = eqx.tree_at(lambda t: t.states.x, traj, x)
    folder = tmp_path_factory.mktemp("run") / "tiny"
    folder.mkdir()
    traj.save(folder / "trajectory.nc", pr.game, x_star=x_star, coalition_names=("red", "blue"))
    scene = {"box": [-5.0, 5.0, -5.0, 5.0], "centres": [[-5.0, 0.0], [5.0, 0.0]],
             "lines": [[-5.0, -3.0], [5.0, 3.0]], "coalition_names": ["red", "blue"], "heading": 2,
             "roles": ["intruder", "defender", "intruder", "defender"]}
    (folder / "summary.json").write_text(json.dumps({
        "scenario": "tiny", "scene": scene, "simulation": {"cost_scale": 0.03},
        "provenance": {"resolved_scenario": GRAPHS}}))
    return folder


def _capture(monkeypatch):
    """Every figure saved through the figures' modules, by file name (the files are written too)."""
    import jaxne.figures._paper as paper
    import jaxne.figures._plots as plots

    figures = {}
    for mod in (plots, paper):
        real = mod.atomic_savefig

        def keep(fig, path, real=real, **kw):
            figures[pathlib.Path(path).name] = fig
            real(fig, path, **kw)

        monkeypatch.setattr(mod, "atomic_savefig", keep)
    return figures


def _page_inches(pdf: pathlib.Path) -> tuple[float, float]:
    box = re.search(rb"/MediaBox\s*\[\s*0 0 ([\d.]+) ([\d.]+)\s*\]", pdf.read_bytes())
    return float(box.group(1)) / 72.0, float(box.group(2)) / 72.0


def _texts(fig):
    return [t for t in fig.findobj(Text) if t.get_visible() and t.get_text().strip()]


def _agent_boxes(fig, names):
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from jaxne.figures._plots import text_box

    canvas = FigureCanvasAgg(fig)  # pyplot's canvas is gone once the figure is closed
    canvas.draw()
    renderer = canvas.get_renderer()
    ax = fig.axes[0]
    return [text_box(a, renderer) for a in ax.texts if a.get_text() in names]


def _overlaps(boxes):
    return [(i, j) for i in range(len(boxes)) for j in range(i) if boxes[i].overlaps(boxes[j])]


def test_every_figure_of_a_saved_run_in_paper_style_is_one_column_8pt_with_labels_apart(
        saved_run, tmp_path, monkeypatch):
    figures = _capture(monkeypatch)
    out = tmp_path / "paper"
    assert main(["plot", str(saved_run), "--style", "paper", "--format", "pdf", "--out", str(out)]) == 0
    names = sorted(p.name for p in out.glob("*.pdf"))
    assert names == sorted(["battlefield.pdf", "headings.pdf", "local_multipliers.pdf",
                            "coupling_multipliers.pdf", "error.pdf"])
    for name in names:
        width, height = _page_inches(out / name)
        assert width == pytest.approx(3.5, abs=1e-3), (name, width)
        assert 1.5 < height < 4.5, (name, height)
        sizes = {t.get_fontsize() for t in _texts(figures[name])}
        assert sizes == {8.0}, (name, sizes)
        assert not any(t.get_text() for ax in figures[name].axes for t in (ax.title,))  # no titles
    agents = {"agent 0", "agent 1", "agent 2", "agent 3"}
    boxes = _agent_boxes(figures["battlefield.pdf"], agents)
    assert len(boxes) == 4 and _overlaps(boxes) == []


def test_labels_do_overlap_without_the_placement(saved_run, tmp_path, monkeypatch):
    """The overlap check can fail: with the labels left at their first guess, they collide."""
    import jaxne.figures._plots as plots

    figures = _capture(monkeypatch)
    monkeypatch.setattr(plots, "place_labels", lambda fig, ax, anns, pts, **kw: None)
    jaxne.figures.replot(saved_run, tmp_path, style="paper")
    boxes = _agent_boxes(figures["battlefield.pdf"], {"agent 0", "agent 1", "agent 2", "agent 3"})
    assert _overlaps(boxes) != []


def test_screen_style_keeps_its_png_and_formats_and_dpi_are_flags(saved_run, tmp_path):
    from PIL import Image

    files = jaxne.figures.replot(saved_run, tmp_path / "screen")
    assert "battlefield.png" in files and "headings.png" in files
    with Image.open(tmp_path / "screen" / "error.png") as im:
        assert im.size == (880, 495)
    assert main(["plot", str(saved_run), "--format", "svg", "--dpi", "150", "--out",
                 str(tmp_path / "svg")]) == 0
    assert (tmp_path / "svg" / "battlefield.svg").read_text().lstrip().startswith("<?xml")
    assert main(["plot", str(saved_run), "--style", "paper", "--format", "png", "--dpi", "200",
                 "--out", str(tmp_path / "png")]) == 0
    with Image.open(tmp_path / "png" / "error.png") as im:
        assert im.size[0] == 700  # 3.5 in at 200 dpi
    with pytest.raises(SystemExit) as bad:  # argparse's one-line error
        main(["plot", str(saved_run), "--format", "eps"])
    assert bad.value.code == 2
    assert main(["plot", str(saved_run), "--dpi", "1"]) == 2


def test_headings_wrap_and_say_so_with_the_plant_name(saved_run, tmp_path, monkeypatch):
    from jaxne.figures._plots import wrap_degrees

    w = wrap_degrees(np.deg2rad(np.array([[170.0, -315.0, 540.0], [190.0, -310.0, 541.0]])))
    assert np.isnan(w[1, 0]) and w[0, 0] == pytest.approx(170.0)  # broken at the wrap
    assert np.allclose(w[:, 1], [45.0, 50.0]) and np.allclose(w[0, 2], 180.0)
    assert np.isnan(w[1, 2])  # 180 -> -179: a wrap, not a line across the plot
    figures = _capture(monkeypatch)
    jaxne.figures.replot(saved_run, tmp_path)
    ax = figures["headings.png"].axes[0]
    assert "psi" in ax.get_ylabel() and "wrapped" in ax.get_ylabel() and "phi" not in ax.get_ylabel()
    data = np.concatenate([line.get_ydata() for line in ax.get_lines()])
    assert np.nanmax(data) <= 180.0 and np.nanmin(data) > -180.0


def test_multipliers_tell_active_constraints_apart_and_name_them(saved_run, tmp_path, monkeypatch):
    from jaxne.figures._plots import INACTIVE

    figures = _capture(monkeypatch)
    jaxne.figures.replot(saved_run, tmp_path)
    ax = figures["local_multipliers.png"].axes[0]
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    active = [t for t in legend if ", row " in t]
    colours = {(line.get_color(), line.get_linestyle()) for line in ax.get_lines()
               if line.get_color() != INACTIVE and len(line.get_xdata()) > 2}
    assert active and len(colours) == len(active)  # one colour (and style) per active constraint
    off = [int(re.search(r"\((\d+)\)", t).group(1)) for t in legend if t.startswith("inactive")]
    n, q = 4, len(ax.get_lines()) // 4
    assert len(active) + sum(off) == n * q  # every constraint is in the legend, active or not


def test_a_problem_that_is_not_the_usv_has_nothing_of_the_usv(tmp_path, monkeypatch):
    """Two-link arms (no box): configurations.png, joint names and radians on the axes, no
    supply line in any title, no (N or N m) on Monte Carlo's peak control."""
    from jaxne.figures._plots import FigureLabels, montecarlo_figures, plot_all

    figures = _capture(monkeypatch)
    pr = load(TINY)
    traj = pr.simulate(t1=0.2, progress=False)
    labels = FigureLabels(("q1", "q2", "q3"), ("rad", "rad", "rad"), ("N m",) * 3)
    files = plot_all(traj, pr.game, tmp_path, scene=jaxne.Scene(coalition_names=("A", "B")),
                     name="arms", labels=labels)
    assert files[0] == "configurations.png" and "battlefield.png" not in files
    ax = figures["configurations.png"].axes[0]
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("q1 (rad)", "q2 (rad)")
    titles = " ".join(fig.axes[0].get_title() for fig in figures.values())
    assert "supply" not in titles and "box" not in titles and "x[0]" not in titles
    from jaxne.batch._stats import MCResult

    ts = np.linspace(0, 1, 5)
    res = MCResult(ts=ts, error=np.ones((3, 5)), effort=np.ones((3, 5)), peak_u=np.ones(3),
                   d_hat=np.ones((3, 4)), mu_error=np.ones((3, 4)), finite=np.ones(3, bool), stats={},
                   record={"force_units": ["N m", "N m"]})
    montecarlo_figures(res, tmp_path, name="arms")
    hist_titles = [a.get_title() for a in figures["mc_histograms.png"].axes]
    assert any("peak control" in t and "(N m)" in t for t in hist_titles)
    assert not any("N or N m" in t for t in hist_titles)


def test_the_animation_carries_the_centres_lines_and_legend(saved_run, tmp_path, monkeypatch):
    import matplotlib.animation as animation

    seen = {}
    real = animation.FuncAnimation

    def spy(fig, *a, **kw):
        seen["fig"] = fig
        return real(fig, *a, **kw)

    monkeypatch.setattr(animation, "FuncAnimation", spy)
    path = jaxne.figures.animate(saved_run, tmp_path, frames=3)
    assert path.name == "battlefield.gif"
    ax = seen["fig"].axes[0]
    legend = {t.get_text() for t in ax.get_legend().get_texts()}
    assert {"red", "blue", "command centre", "supply line", "NE (oracle)"} <= legend
    assert any(line.get_linestyle() == "--" for line in ax.get_lines())  # the supply lines
    assert ax.get_xlabel() == "x (m)" and ax.get_ylabel() == "y (m)"
    plt.close("all")


def test_the_papers_figures_from_a_saved_run(saved_run, tmp_path, monkeypatch):
    figures = _capture(monkeypatch)
    assert main(["plot", str(saved_run), "--paper", "--out", str(tmp_path)]) == 0
    names = sorted(p.name for p in tmp_path.glob("*.pdf"))
    assert names == ["paper_fig2_graphs.pdf", "paper_fig3_results.pdf", "paper_fig4_multipliers.pdf"]
    for name in names:
        assert _page_inches(tmp_path / name)[0] == pytest.approx(3.5, abs=1e-3)
        assert {t.get_fontsize() for t in _texts(figures[name])} == {8.0}, name
    graph = figures["paper_fig2_graphs.pdf"]
    nodes = [t.get_text() for t in _texts(graph) if t.get_text().isdigit()]
    assert sorted(nodes) == sorted([str(k) for k in range(1, 7)] * 4)  # (a) 6, (b) 6, (c) 12
    assert main(["plot", str(saved_run.parent), "--paper"]) == 2  # not a run: one-line error
