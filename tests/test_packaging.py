"""The package as a user installs it: a wheel with the shipped scenarios, run from elsewhere."""

import os
import pathlib
import subprocess
import sys
import zipfile

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]


@pytest.mark.slow  # a wheel build, an install and a 12-USV run: ../shared/tools/fresh-install-check
def test_wheel_ships_the_scenarios_and_runs_outside_the_repository(tmp_path):  # does it too
    wheels = tmp_path / "wheels"
    subprocess.run([sys.executable, "-m", "pip", "wheel", str(ROOT), "--no-deps", "--no-build-isolation",
                    "-q", "-w", str(wheels)], check=True, cwd=tmp_path)
    (wheel,) = wheels.glob("jaxne-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    assert {"jaxne/scenarios/usv-paper.toml", "jaxne/scenarios/usv-monotone.toml"} <= set(names)
    site = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(site),
                    str(wheel)], check=True, cwd=tmp_path)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    env = {**os.environ, "PYTHONPATH": str(site)}
    code = ("import sys, jaxne; from jaxne.cli import main; print('FROM', jaxne.__file__)\n"
            "print('usv-paper', jaxne.scenarios.load('usv-paper').game.n)\n"
            "sys.exit(main(['run', 'usv-monotone', '--t1', '1', '--out', 'out', '--quiet']))")
    proc = subprocess.run([sys.executable, "-c", code], cwd=elsewhere, env=env, capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert f"FROM {site}" in proc.stdout
    assert "usv-paper 12\n" in proc.stdout, proc.stdout
    assert (elsewhere / "out" / "usv-monotone" / "summary.json").is_file()
    assert (elsewhere / "out" / "usv-monotone" / "trajectory.nc").is_file()
