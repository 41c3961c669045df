"""Fuzzing the scenario loader: whatever the file holds, only the project's own errors come out.

Two levels: random edits of the shipped scenarios' parsed tables (delete a key, replace a value
by any TOML value, add an unknown key, at any depth, including inside arrays), and random TOML
text. Each case either loads or raises a :class:`jaxne.JaxneError`; any other exception (a
``KeyError``, ``IndexError``, ``MemoryError``, numpy's ``ValueError`` ...) fails the test.
"""

import copy
import math

import pytest
from conftest import examples
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_cli_fuzz import _chunk_edit, _edit_json  # the edits of result files the CLI reads

from jaxne import scenarios
from jaxne.errors import JaxneError
from jaxne.scenarios import read_tables

BASES = {name: read_tables(name)[0] for name in ("usv-paper", "usv-monotone")}

scalars = st.one_of(
    st.booleans(), st.integers(-(2**63), 2**63 - 1), st.integers(-3, 20),
    st.floats(allow_nan=True, allow_infinity=True), st.floats(-1e3, 1e3),
    st.text(max_size=8), st.sampled_from(["R1", "B6", "paper", "exact", "tanh", "USV3DOF", "x0"]),
)
values = st.recursive(scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=6), st.dictionaries(st.text(max_size=6), inner, max_size=3)),
    max_leaves=12)


@st.composite
def edited(draw):
    data = copy.deepcopy(BASES[draw(st.sampled_from(sorted(BASES)))])
    for _ in range(draw(st.integers(1, 3))):
        if data:  # the tables as a whole stay a table
            data = _edit_json(draw, data, values)
    return data


def _only_own_errors(call):
    try:
        call()
    except JaxneError as exc:
        msg = str(exc)
        assert msg and "Fix:" in msg, msg


@settings(max_examples=examples(2500), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(edited())
def test_edited_scenarios_raise_only_jaxne_errors(data):
    _only_own_errors(lambda: scenarios.from_dict(data))


@settings(max_examples=examples(500), deadline=None)
@given(st.text(max_size=200))
def test_random_text_raises_only_jaxne_errors(text):
    _only_own_errors(lambda: scenarios.loads(text))


@settings(max_examples=examples(300), deadline=None)
@given(st.dictionaries(st.sampled_from(["scenario", "gains", "simulation", "red", "graphs", "x"]),
                       values, max_size=6))
def test_random_tables_raise_only_jaxne_errors(data):
    _only_own_errors(lambda: scenarios.from_dict(data))


@pytest.mark.parametrize("name", sorted(BASES))
def test_unedited_bases_load(name):
    sc = scenarios.from_dict(copy.deepcopy(BASES[name]))
    assert sc.name == name and math.isfinite(sc.t1)


# ------------------------------------------------------------------------------ chunk files
@pytest.fixture(scope="module")
def chunk_file(tmp_path_factory):
    """``(path, expect, shapes)``: a chunk file of 2 samples, 4 save times and 4 agents as
    Monte Carlo writes it, what its run expects of its metadata, and its arrays' shapes."""
    import numpy as np

    from jaxne.batch._chunks import chunk_shapes, save_chunk

    shapes = chunk_shapes(2, 4, 4)
    meta = {"seed": 0, "key": [0, 0], "n_samples": 4, "chunk": 2, "t1": 0.3, "config": "0123456789abcdef",
            "code": "fedcba9876543210", "chunk_index": 1}
    arrays = {f: np.random.default_rng(0).random(s) for f, s in shapes.items()}
    arrays["finite"] = np.ones(2, dtype=bool)
    path = tmp_path_factory.mktemp("chunk") / "chunk_00001.npz"
    save_chunk(path, arrays, {**meta, "samples": [2, 4], "process": 0})
    return path, {k: v for k, v in meta.items() if k != "seed"}, shapes


@settings(max_examples=examples(1000, 100), deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(data=st.data())
def test_edited_chunk_files_raise_only_jaxne_errors_or_load_as_the_run_expects(data, chunk_file, tmp_path):
    """Random edits of a chunk file (its metadata, an array's shape or type, its bytes): the
    loader returns the arrays with the shapes the run expects, or raises a one-line
    :class:`jaxne.JaxneError` with its fix; nothing else (tests/test_cli_fuzz.py runs the same
    edits through ``jaxne montecarlo --resume``)."""
    import shutil
    import uuid

    from jaxne.batch._chunks import load_chunk

    pristine, expect, shapes = chunk_file
    path = pristine.parent / f"{uuid.uuid4().hex}.npz"
    shutil.copy(pristine, path)
    _chunk_edit(data.draw, path)
    try:
        arrays = load_chunk(path, expect, shapes)
    except JaxneError as exc:
        msg = str(exc)
        assert "\n" not in msg and "Fix:" in msg and str(path) in msg, msg
        return
    for name, shape in shapes.items():
        assert arrays[name].shape == shape and arrays[name].dtype.kind in "biuf", (name, arrays[name])
