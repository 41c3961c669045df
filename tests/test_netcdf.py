"""``trajectory.nc`` describes itself (issue 32): units, dimension labels, CF attributes; and
its readers refuse a damaged file with one line (issue 30, item 6).

Two real runs at a short horizon (``jaxne run usv-monotone`` and ``examples/custom_game.toml``)
are read twice: with xarray and with the low-level netCDF reader of the file's format
(``scipy.io.netcdf_file`` for netCDF3, which xarray writes when neither netCDF4 nor h5netcdf is
installed; ``h5netcdf`` or ``netCDF4`` for netCDF4 files).
"""

import json
import pathlib
import re
import shutil

import numpy as np
import pytest
from conftest import point_mass_problem

import jaxne
from jaxne.cli import main
from jaxne.errors import ValidationError
from jaxne.plants import USV3DOF, TwoLinkArm

EXAMPLES = pathlib.Path(__file__).resolve().parents[1] / "examples"

#: the symbols a unit in these files is made of (UDUNITS spelling)
SI = {"m", "s", "kg", "N", "rad", "J", "W", "Pa", "A", "V", "K", "Hz"}


def is_unit(text) -> bool:
    """A physical unit as UDUNITS writes a product (``"kg m2 s-1"``, ``"N m"``, ``"m-1"``) or ``"1"``."""
    if not isinstance(text, str) or not text:
        return False
    if text == "1":
        return True
    return all((m := re.fullmatch(r"([A-Za-z]+)(-?[1-9][0-9]*)?", p)) and m[1] in SI for p in text.split())


def unit_problems(name, var, sizes) -> list[str]:
    """What is wrong with ``var``'s ``units``: one unit, or (where the entries of the array have
    different units) one per entry of ``coord`` or ``parameter``, said so in its ``comment``."""
    units = var.attrs.get("units")
    if is_unit(units):
        return []
    entries = units.split(", ") if isinstance(units, str) else []
    along = [d for d in ("coord", "parameter") if sizes.get(d) == len(entries)
             and (d in var.dims or name == "d_hat")]  # d_hat: one bound on every coordinate
    if len(entries) > 1 and all(is_unit(u) for u in entries) and along and \
            "one unit per entry" in var.attrs.get("comment", ""):
        return []
    return [f"{name}: units {units!r}"]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """``{name: folder}`` of two short real runs written by the CLI."""
    out = tmp_path_factory.mktemp("runs")
    folders = {}
    for scenario, name in (("usv-monotone", "usv-monotone"),
                           (str(EXAMPLES / "custom_game.toml"), "custom-game")):
        assert main(["run", scenario, "--t1", "0.5", "--out", str(out), "--quiet"]) == 0
        folders[name] = out / name
    return folders


def low_level(path):
    """``(dimensions, variables, global attributes)`` of ``path`` from the netCDF reader of its
    format, without xarray: dimensions ``{name: size}``, variables ``{name: (dims, kind,
    attrs)}`` with kind ``"char"`` for character arrays."""
    head = pathlib.Path(path).read_bytes()[:4]
    if head.startswith(b"CDF"):
        from scipy.io import netcdf_file

        with netcdf_file(path, "r", mmap=False) as f:
            variables = {k: (v.dimensions, "char" if v.typecode() == "c" else v.typecode(),
                             {a: (b.decode() if isinstance(b, bytes) else b)
                              for a, b in v._attributes.items()}) for k, v in f.variables.items()}
            attrs = {a: (b.decode() if isinstance(b, bytes) else b) for a, b in f._attributes.items()}
            return dict(f.dimensions), variables, attrs
    h5netcdf = pytest.importorskip("h5netcdf")
    with h5netcdf.File(path, "r") as f:
        variables = {k: (v.dimensions, "char" if v.dtype.kind in "OSU" else v.dtype.kind,
                         dict(v.attrs)) for k, v in f.variables.items()}
        return {k: d.size for k, d in f.dimensions.items()}, variables, dict(f.attrs)


def empty_strings(attrs) -> list[str]:
    return [k for k, v in attrs.items() if isinstance(v, (str, bytes)) and not v.strip()]


@pytest.mark.parametrize("name", ["usv-monotone", "custom-game"])
def test_every_variable_has_a_unit_and_every_dimension_a_label(runs, name):
    """With xarray: every numeric variable has ``long_name`` and a physical unit (or ``1``),
    every dimension a coordinate variable, ``Conventions`` is CF-1.10, no attribute is an empty
    string, and a run without a fault has no ``t_fault``. The low-level reader sees the same."""
    import xarray as xr

    path = runs[name] / "trajectory.nc"
    plant = USV3DOF() if name == "usv-monotone" else TwoLinkArm()
    with xr.open_dataset(path) as ds:
        assert ds.attrs["Conventions"] == "CF-1.10" and "t_fault" not in ds.attrs
        bad = []
        for k, var in ds.variables.items():
            if var.dtype.kind in "fi" and "flag_values" not in var.attrs:
                bad += unit_problems(k, var, ds.sizes)
            if var.dtype.kind in "fi" and k not in ds.dims and not var.attrs.get("long_name"):
                bad.append(f"{k}: no long_name")
            bad += [f"{k}.{a}: empty" for a in empty_strings(var.attrs)]
        assert bad == [] and empty_strings(ds.attrs) == []
        for d in ds.dims:
            assert d in ds.coords and ds[d].dims == (d,), d
        assert list(ds["coord"].values) == list(plant.labels().coordinates)
        assert list(ds["coord_units"].values) == list(plant.labels().units)
        assert list(ds["parameter"].values) == list(plant.param_names)
        assert ds["x"].sel(coord=ds["coord"].values[-1]).coord_units.item() == "rad"
        names = ds["coalition"].attrs["flag_meanings"].split()
        assert names == ["red", "blue"] and list(ds["coalition_name"].values) == \
            [names[c] for c in ds["coalition"].values]
        for d in ("local", "coupling", "member"):
            assert list(ds[d].values) == list(range(ds.sizes[d]))
        if name == "usv-monotone":  # one array, three units: one per coordinate, said so
            assert ds["x"].attrs["units"] == "m, m, rad" and ds["u"].attrs["units"] == "N, N, N m"
            assert ds["xdot"].attrs["units"] == "m s-1, m s-1, rad s-1"
        else:
            assert ds["x"].attrs["units"] == "rad" and ds["tau"].attrs["units"] == "N m"
            assert ds["mu_hat"].attrs["units"].split(", ")[3] == "kg m2 s-2"
    dims, variables, attrs = low_level(path)
    assert attrs["Conventions"] == "CF-1.10" and empty_strings(attrs) == [] and "t_fault" not in attrs
    chars = {v[0][-1] for v in variables.values() if v[1] == "char"}  # a string's length dimension
    for d in dims:
        if d in variables:
            assert variables[d][0][0] == d, d
        else:
            assert d in chars and all(v[0][-1] == d for v in variables.values() if d in v[0]), d
    for k, (_, kind, vattrs) in variables.items():
        assert empty_strings(vattrs) == [], k
        if kind != "char" and "flag_values" not in vattrs:
            assert "units" in vattrs, k


def test_the_layout_before_issue_32_still_loads(runs, tmp_path):
    """A file as jaxne wrote it before (``plant units``, ``t_fault = ""``, no labels on
    ``parameter``, ``local``, ``coupling``, ``member``, no ``Conventions``) loads and re-plots."""
    import xarray as xr

    run = runs["custom-game"]
    old = tmp_path / "old"
    old.mkdir()
    shutil.copy(run / "summary.json", old / "summary.json")
    with xr.open_dataset(run / "trajectory.nc") as ds:
        ds = ds.load()
    new = jaxne.load_trajectory(run / "trajectory.nc")
    ds = ds.drop_vars(["coalition_name", "coord_units", "force_units", "parameter_units",
                       "parameter", "local", "coupling", "member"])
    for k in ds.data_vars:
        ds[k].attrs = {"long_name": ds[k].attrs["long_name"], "units": "plant units"}
    ds["coalition"].attrs = {}
    ds.attrs = {k: v for k, v in ds.attrs.items() if k not in ("Conventions", "title", "source", "plant")}
    ds.attrs["t_fault"] = ""
    ds.to_netcdf(old / "trajectory.nc")
    back = jaxne.load_trajectory(old / "trajectory.nc")
    assert back.t_fault is None and back.status == new.status
    assert np.array_equal(np.asarray(back.states.xi), np.asarray(new.states.xi))
    from jaxne.figures._replot import load_result

    traj, game, x_star, scene, title, cost_scale = load_result(old)
    assert game.num_coalitions == 2 and game.q == 4 and scene.coalition_names == ("red", "blue")


def _damage(ds, case):
    if case == "no coalition":
        return ds.drop_vars("coalition")
    if case == "missing variable":
        return ds.drop_vars("zeta")
    if case == "wrong shape":
        ds["x"] = ds["x"].transpose("time", "coord", "agent")
        return ds
    if case == "coalition not integers":
        return ds.assign_coords(coalition=("agent", ds["coalition"].values + 0.5))
    if case == "time not increasing":
        return ds.assign_coords(time=("time", ds["time"].values[::-1].copy()))
    key, value = {"t_fault text": ("t_fault", "soon"), "t_fault nan": ("t_fault", float("nan")),
                  "fault_agents text": ("fault_agents", "[1,"), "fault_agents range": ("fault_agents", "[99]"),
                  "gains text": ("gains", "{"), "unknown status": ("status", "fine")}[case]
    ds.attrs[key] = value
    return ds


CASES = {"no coalition": "has no coalition coordinate", "missing variable": "has no variable zeta",
         "wrong shape": "variable 'x' has dimensions", "coalition not integers": "coalition coordinate",
         "time not increasing": "time coordinate", "t_fault text": "t_fault = 'soon'",
         "t_fault nan": "t_fault = nan", "fault_agents text": "fault_agents = '\\[1,'",
         "fault_agents range": "fault_agents = '\\[99\\]'", "gains text": "gains = '{'",
         "unknown status": "status = 'fine'"}


@pytest.mark.parametrize("case", sorted(CASES))
def test_a_damaged_trajectory_is_refused_in_one_line(runs, tmp_path, capsys, case):
    """load_trajectory raises ValidationError naming the file, what is wrong and the fix;
    ``jaxne plot`` on the folder exits 2 with that one line."""
    import xarray as xr

    run = runs["custom-game"]
    folder = tmp_path / "run"
    folder.mkdir()
    shutil.copy(run / "summary.json", folder / "summary.json")
    with xr.open_dataset(run / "trajectory.nc") as ds:
        ds = ds.load()
    _damage(ds, case).to_netcdf(folder / "trajectory.nc")
    path = folder / "trajectory.nc"
    with pytest.raises(ValidationError, match=CASES[case]) as err:
        jaxne.load_trajectory(path)
    text = str(err.value)
    assert "\n" not in text and str(path) in text and "Fix:" in text, text
    assert main(["plot", str(folder)]) == 2
    out = capsys.readouterr().err.strip()
    assert out.count("\n") == 0 and re.search(CASES[case], out) and "Fix:" in out, out


def test_a_summary_that_is_not_a_run_is_refused_in_one_line(runs, tmp_path, capsys):
    """``summary.json`` holding a list, an unknown scene field or a bad cost_scale: one line."""
    run = runs["custom-game"]
    summary = json.loads((run / "summary.json").read_text())
    for text, match in (("[]", "holds a JSON list"),
                        (json.dumps({**summary, "scene": {"boxx": 1}}), "scene is not"),
                        (json.dumps({**summary, "simulation": {"cost_scale": "big"}}), "cost_scale")):
        folder = tmp_path / f"s{len(text)}"
        folder.mkdir()
        shutil.copy(run / "trajectory.nc", folder / "trajectory.nc")
        (folder / "summary.json").write_text(text)
        assert main(["plot", str(folder)]) == 2
        out = capsys.readouterr().err.strip()
        assert out.count("\n") == 0 and match in out and "Fix:" in out, out


def test_a_plant_that_declares_nothing_and_a_game_without_constraints(tmp_path):
    """A user plant with no declarations: coordinates ``x[0]``, units ``1`` with a comment
    saying so; a game without local or coupling constraints (empty ``omega``, ``lam``,
    ``rho``: netCDF3 has no empty dimension) still reads back; a fault's time is a number."""
    import xarray as xr

    from jaxne import Trajectory
    from jaxne.dynamics import LoopOutputs

    problem = point_mass_problem(1.0)
    loop, y0 = problem.build()
    T = 3
    states = jax_stack(y0, T)
    u = np.ones((T, 4, 1))
    traj = Trajectory(ts=np.arange(T) * 0.5, states=states, status="diverged", message="diverged",
                      t_fault=0.75, fault_agents=(1, 2), wall_time=1.0, loop=loop, gains=problem.gains,
                      saved_outputs=LoopOutputs(u=u, e=-u, tau=2 * u))
    path = traj.save(tmp_path / "t.nc", problem.game, x_star=np.zeros((4, 1)))
    with xr.open_dataset(path) as ds:
        assert list(ds["coord"].values) == ["x[0]"] and ds["x"].attrs["units"] == "1"
        assert "PointMass declares no units" in ds["x"].attrs["comment"]
        assert ds["xdot"].attrs["units"] == "s-1" and ds["parameter_units"].values.tolist() == ["1"]
        assert ds.attrs["t_fault"] == 0.75 and "local" not in ds.dims and "omega" not in ds
        assert all(is_unit(ds[k].attrs["units"]) for k in ds.data_vars)
    back = jaxne.load_trajectory(path)
    assert back.t_fault == 0.75 and back.fault_agents == (1, 2) and back.status == "diverged"
    assert back.states.omega.shape == (T, 4, 0) and back.states.lam.shape == (T, 4, 0)
    assert np.array_equal(np.asarray(back.inputs()), 2 * u)


def jax_stack(y0, T):
    import jax

    return jax.tree.map(lambda a: np.stack([np.asarray(a)] * T), y0)


def test_plant_declarations_are_checked_when_the_plant_is_made():
    """A declaration that does not fit the plant names ``Class.attribute`` and the fix."""
    from conftest import PointMass

    class Two(PointMass):
        units = ("m", "s")

    class Keys(PointMass):
        parameter_units = {"mass": "kg"}

    class Comma(PointMass):
        force_units = ("N, m",)

    for cls, match in ((Two, r"Two.units: must hold one non-empty string per coordinate \(1\)"), (Keys, "Keys.parameter_units: must map"),
                       (Comma, "Comma.force_units: a unit may not contain a comma")):
        with pytest.raises(ValidationError, match=match):
            cls()
