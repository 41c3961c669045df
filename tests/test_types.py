"""Static types: ``pyright`` (basic mode, ``pyrightconfig.json`` at the repository root) reports
no error on ``jaxne/`` (issue 33 item 4).

Runs the ``pyright`` of this interpreter (``python -m pyright``, the PyPI wrapper) or the one on
``PATH``; skipped, with the reason, when neither is installed (``pip install pyright``). It takes
about 45 s on the 2-core machine.
"""

from __future__ import annotations

import importlib.util
import json
import pathlib
import shutil
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]


def _pyright() -> list[str] | None:
    """The command that runs pyright here, or ``None`` when none is installed or it cannot start."""
    candidates = []
    if importlib.util.find_spec("pyright") is not None:
        candidates.append([sys.executable, "-m", "pyright"])
    if shutil.which("pyright"):
        candidates.append([shutil.which("pyright")])
    for cmd in candidates:
        try:
            done = subprocess.run([*cmd, "--version"], capture_output=True, text=True, timeout=300)
        except (OSError, subprocess.TimeoutExpired):
            continue
        if done.returncode == 0 and "pyright" in done.stdout.lower():
            return cmd
    return None


def test_pyright_reports_no_error_on_the_package():
    cmd = _pyright()
    if cmd is None:
        pytest.skip("pyright is not installed (pip install pyright)")
    done = subprocess.run([*cmd, "--outputjson", "--project", str(ROOT / "pyrightconfig.json")],
                          cwd=ROOT, capture_output=True, text=True, timeout=900)
    try:
        report = json.loads(done.stdout)
    except ValueError:
        pytest.fail(f"pyright printed no JSON report (exit {done.returncode}):\n{done.stdout}\n"
                    f"{done.stderr}")
    errors = [d for d in report["generalDiagnostics"] if d["severity"] == "error"]
    lines = [f"{d['file'].replace(str(ROOT) + '/', '')}:{d['range']['start']['line'] + 1}: "
             f"{d['message']} ({d.get('rule', '')})" for d in errors]
    print("\n".join(lines))
    assert report["summary"]["filesAnalyzed"] > 0
    assert not errors, f"pyright: {len(errors)} errors on jaxne/:\n" + "\n".join(lines)
