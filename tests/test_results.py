"""Results that last: trajectory files read back exactly, --set and --config-only, verdicts."""

import json
import pathlib

import numpy as np
import pytest

import jaxne
from jaxne.cli import main
from jaxne.run import VERDICTS, classify
from jaxne.scenarios import load, loads

TINY = pathlib.Path(__file__).with_name("data") / "tiny.toml"


@pytest.fixture(scope="module")
def tiny_run():
    pr = load(TINY)
    return pr, pr.simulate(t1=0.5, progress=False), jaxne.solve_ne(pr.game).x


def test_saved_trajectory_reads_back_exactly(tmp_path, tiny_run):
    """Trajectory.save then jaxne.load_trajectory: every LoopState field, the controls and the
    status come back bit for bit; xarray alone reads the same numbers."""
    import xarray as xr

    pr, traj, x_star = tiny_run
    path = traj.save(tmp_path / "t.nc", pr.game, x_star=x_star, attrs={"note": "test"})
    back = jaxne.load_trajectory(path)
    for name in ("x", "xdot", "mu_hat", "d_hat", "eta", "theta", "omega", "lam", "rho", "xi", "zeta", "s"):
        assert np.array_equal(np.asarray(getattr(back.states, name)), np.asarray(getattr(traj.states, name))), name
    assert np.array_equal(back.ts, traj.ts) and back.status == traj.status and back.message == traj.message
    for a, b in zip(back.controls(), traj.controls()):
        assert np.array_equal(np.asarray(a), np.asarray(b))
    assert back.gains.to_dict() == traj.gains.to_dict()
    with xr.open_dataset(path) as ds:
        assert ds["s"].dims == ("time", "agent", "other", "coord")
        assert np.allclose(ds["error"].values, np.asarray(traj.error_to(x_star)), rtol=0, atol=0)
        assert json.loads(ds.attrs["jaxne"]) == {"note": "test"}


def test_set_overrides_and_config_only(capsys):
    """--set takes dotted TOML keys with TOML values and is checked like the file;
    --config-only prints the resolved scenario, which loads back to the same tables."""
    assert main(["run", "usv-monotone", "--config-only", "--set", "gains.alpha=2.5",
                 "--set", "simulation.dt=5e-4"]) == 0
    text = capsys.readouterr().out
    again = loads(text)
    assert again.gains.alpha == 2.5 and again.options.dt == 5e-4
    assert again.config == load("usv-monotone", {"gains.alpha": 2.5, "simulation.dt": 5e-4}).config
    assert main(["run", str(TINY), "--config-only"]) == 0  # a python kind: its build path made absolute
    assert loads(capsys.readouterr().out).game.n == load(TINY).game.n
    for bad, field in (("gains.alfa=1", "gains.alfa"), ("gains.alpha=-1", "gains.alpha"),
                       ("nonsense", "--set"), ("gains.alpha.x=1", "gains.alpha")):
        assert main(["run", "usv-monotone", "--config-only", "--set", bad]) == 2
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0 and field in err and "Fix:" in err, err


def _curve(ts, kind):
    return {"settled": 1e-3 + 0 * ts, "converging": np.exp(-0.05 * ts),
            "oscillating": 0.5 + 0.2 * np.sin(3.0 * ts), "flat": 0.4 + 0 * ts,
            "rising": 0.4 + 0.01 * ts, "exploding": np.exp(0.5 * ts)}[kind]


@pytest.mark.parametrize("kind, verdict", [("settled", "settled at the NE"), ("converging", "converging"),
                                           ("oscillating", "oscillating"), ("flat", "drifting"),
                                           ("rising", "drifting"), ("exploding", "diverged")])
def test_each_verdict_from_the_error(kind, verdict):
    ts = np.linspace(0.0, 20.0, 201)
    assert classify(ts, _curve(ts, kind)) == verdict
    assert verdict in VERDICTS


def test_verdicts_without_a_reference_ne_use_the_motion():
    ts = np.linspace(0.0, 10.0, 101)
    still = np.ones((101, 2, 2))
    assert classify(ts, x=still, xdot=0 * still) == "settled"
    slowing = np.exp(-0.2 * ts)[:, None, None] * np.ones((1, 2, 2))
    assert classify(ts, x=np.cumsum(slowing, axis=0), xdot=slowing) == "converging"
    drift = np.ones((101, 2, 2))
    assert classify(ts, x=ts[:, None, None] * drift, xdot=drift) == "drifting"
    wave = np.sin(4 * ts)[:, None, None] * drift
    assert classify(ts, x=wave, xdot=4 * np.cos(4 * ts)[:, None, None] * drift) == "oscillating"


def test_faults_and_short_runs_are_never_settled():
    ts = np.linspace(0.0, 1.0, 11)
    assert classify(ts, 1e-4 + 0 * ts, status="diverged") == "diverged"
    assert classify(ts, 1e-4 + 0 * ts, status="non-finite") == "diverged (non-finite)"
    assert classify(ts, 1e-4 + 0 * ts, status="max_steps") == "stopped (max_steps)"
    assert classify(ts[:3], np.ones(3)) == "too short to judge"  # what --t1 1e-9 gives


def test_figures_say_what_they_show(tmp_path, tiny_run, monkeypatch):
    """Roles in the battlefield's legend, labels of coincident agents apart, the coupling limit
    named as a limit on the mean, multipliers divided by cost_scale (said on the axis), and
    whole-number counts on the Monte Carlo histograms."""
    import jaxne.figures._plots as plots
    from jaxne.batch._stats import MCResult, statistics

    figures = {}
    monkeypatch.setattr(plots, "atomic_savefig", lambda fig, path, **kw: figures.__setitem__(path.name, fig))
    pr, traj, x_star = tiny_run
    scene = jaxne.Scene(box=(-5.0, 5.0, -5.0, 5.0), lines=((-4.0, -3.0), (4.0, 3.0)),
                        roles=("intruder", "defender", "intruder", "defender"))
    import equinox as eqx

    same = np.array(traj.states.x)
    same[:, 1] = same[:, 0]  # agents 0 and 1 end at one point
    twin = eqx.tree_at(lambda t: t.states.x, traj, same)
    plots.plot_all(twin, pr.game, tmp_path, x_star=x_star, scene=scene, name="t", cost_scale=0.03)
    ax = figures["battlefield.png"].axes[0]
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert {"intruder (end)", "defender (end)", "start (hollow)"} <= set(labels)
    assert any("limit on the swarm's mean x" in t for t in labels)
    names = {a.get_text(): a for a in ax.texts}
    assert names["agent 0"].xyann != names["agent 1"].xyann  # not on one another
    m = figures["local_multipliers.png"].axes[0]
    assert "cost_scale = 0.03" in m.get_ylabel()
    top = max(float(np.max(line.get_ydata())) for line in m.get_lines() if len(line.get_ydata()) == len(traj.ts))
    assert np.isclose(top, float(np.max(np.asarray(traj.states.omega))) / 0.03)
    ts = np.linspace(0, 1, 11)
    err = np.exp(-np.outer(np.linspace(1, 2, 7), ts))
    res = MCResult(ts=ts, error=err, effort=err, peak_u=np.ones(7), d_hat=np.ones((7, 4)),
                   mu_error=np.ones((7, 4)), finite=np.ones(7, bool),
                   stats=statistics(ts, err, err, np.ones(7), np.ones((7, 4)), np.ones((7, 4)), np.ones(7, bool)))
    plots.montecarlo_figures(res, tmp_path, name="t")
    for hist in figures["mc_histograms.png"].axes:
        ticks = hist.get_yticks()
        assert np.allclose(ticks, np.round(ticks)), ticks
    from matplotlib.ticker import FormatStrFormatter  # minor labels only where the axis spans < a decade

    flat = 1.0 - 0.02 * ts
    plots.error_plot(ts, flat, tmp_path / "narrow.png", title="", ylabel="", levels=())
    plots.error_plot(ts, flat, tmp_path / "wide.png", title="", ylabel="")  # 1e-2, 1e-3 drawn too
    assert isinstance(figures["narrow.png"].axes[0].yaxis.get_minor_formatter(), FormatStrFormatter)
    assert not isinstance(figures["wide.png"].axes[0].yaxis.get_minor_formatter(), FormatStrFormatter)


def test_damaged_or_missing_results_give_one_line_errors(tmp_path, tiny_run, capsys):
    """plot / animate / load_trajectory on what is not a saved run: a one-line error naming the
    problem (exit 2), never a traceback; --frames and --fps bounded; --out must be a folder."""
    pr, traj, x_star = tiny_run
    run = tmp_path / "run"
    run.mkdir()
    good = traj.save(run / "trajectory.nc", pr.game, x_star=x_star)
    (run / "summary.json").write_text(json.dumps({"scenario": "tiny"}))
    cut = tmp_path / "cut.nc"
    cut.write_bytes(good.read_bytes()[:12000])
    for bad in (cut, run / "summary.json", tmp_path / "none.nc"):
        with pytest.raises(jaxne.errors.ValidationError, match="trajectory"):
            jaxne.load_trajectory(bad)
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "summary.json").write_text('{"scenario": ')
    (broken / "trajectory.nc").write_bytes(good.read_bytes())
    cases = [(["plot", str(run / "summary.json")], "is a file, not a folder"),
             (["plot", str(tmp_path / "nope")], "does not exist"),
             (["plot", str(broken)], "not readable JSON"),
             (["animate", str(run), "--frames", "100000"], "--frames"),
             (["animate", str(run), "--fps", "0"], "--fps"),
             (["plot", str(run), "--out", str(run / "summary.json")], "--out: .* is a file"),
             (["run", str(TINY), "--out", str(run / "summary.json")], "--out: .* is a file"),
             (["run", str(TINY), "usv-monotone", "--config-only"], "--config-only")]
    (tmp_path / "trunc").mkdir()
    (tmp_path / "trunc" / "summary.json").write_text("{}")
    (tmp_path / "trunc" / "trajectory.nc").write_bytes(cut.read_bytes())
    cases.append((["plot", str(tmp_path / "trunc")], "not a readable jaxne trajectory"))
    import re

    for argv, match in cases:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0 and re.search(match, err) and "Fix:" in err, (argv, err)
    assert main(["plot", str(run), "--out", str(tmp_path / "figs")]) == 0  # the minimal run re-plots
