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
        node, depth = data, 0
        while True:  # walk down to a container, then edit one of its entries
            keys = list(node) if isinstance(node, dict) else list(range(len(node)))
            if not keys:
                break
            key = draw(st.sampled_from(keys))
            child = node[key]
            if isinstance(child, (dict, list)) and child and draw(st.integers(0, 2)) and depth < 5:
                node, depth = child, depth + 1
                continue
            op = draw(st.sampled_from(["delete", "replace", "replace", "add"]))
            if op == "delete":
                del node[key]
            elif op == "replace":
                node[key] = draw(values)
            elif isinstance(node, dict):
                node[draw(st.text(min_size=1, max_size=6))] = draw(values)
            else:
                node.append(draw(values))
            break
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
