"""Reading the USV-confrontation tables of a scenario file into game, plants, graphs, x0."""

from __future__ import annotations

from typing import cast

import numpy as np
from jaxtyping import Array

from .._graphs import Graph
from .._problem import Scene
from ..disturbances import NoDisturbance, Sinusoids, SquareWaves
from ..errors import InfeasibleError, fail
from ..plants import USV3DOF
from ..plants.usv import TABLE_I, TABLE_I_PRINTED, USV_PARAM_NAMES, check_usv_parameters
from .usv_game import SwarmSpec, usv_confrontation_game

__all__ = ["build_usv"]


def _swarm(t, box_line: float):
    positions = t.get("initial_positions", ("array", (None, 2)))
    m = len(positions)
    n_iv = t.get("n_intruders", int)
    if m < 2:
        fail(f"{t.path}.initial_positions", f"the swarm has {m} USV{'s' if m != 1 else ''}; it needs "
             "at least 2 (one intruder and one defender)", "list at least two initial positions")
    if not 1 <= n_iv < m:
        fail(f"{t.path}.n_intruders", f"must be between 1 and {m - 1} (the swarm has {m} USVs), got {n_iv}",
             "list intruders first, then at least one defender")
    n_df = m - n_iv
    iv_w = t.get("intruder_weights", ("array", (None,)))
    df_w = t.get("defender_weights", ("array", (None,)))
    iv_w = np.broadcast_to(iv_w, (n_iv, 4)) if iv_w.shape == (4,) else iv_w
    df_w = np.broadcast_to(df_w, (n_df, 5)) if df_w.shape == (5,) else df_w
    if iv_w.shape != (n_iv, 4):
        fail(f"{t.path}.intruder_weights", f"expected 4 weights (or {n_iv} rows of 4), got {iv_w.shape}",
             "give l_hat_j1..l_hat_j4")
    if df_w.shape != (n_df, 5):
        fail(f"{t.path}.defender_weights", f"expected 5 weights (or {n_df} rows of 5), got {df_w.shape}",
             "give l_hat_j1..l_hat_j5")
    assign = t.get("assignments", ("array", (n_df,)))
    spec = SwarmSpec(
        n_intruders=n_iv, intruder_weights=np.array(iv_w), defender_weights=np.array(df_w),
        delta=t.get("delta", ("array", (m, 2))),
        attack_angles=np.deg2rad(t.get("attack_angles_deg", ("array", (n_iv,)))),
        assignments=assign.astype(int) - 1, g_tilde=t.get("g_tilde", ("array", (m,))),
        command_centre=t.get("command_centre", ("array", (2,))), supply_line=box_line)
    x0 = np.zeros((m, 3))
    x0[:, :2] = positions
    x0[:, 2] = np.deg2rad(t.get("initial_heading_deg", float))
    return spec, x0, assign


def _edges(t, key, labels, directed):
    raw = t.data.get(key)
    t.used.add(key)
    name = f"{t.path}.{key}"
    if not isinstance(raw, list) or not all(isinstance(e, list) and len(e) == 2 for e in raw):
        fail(name, f"expected a list of pairs, got {raw!r}",
             'write edges as [["R1", "R2"], ...] or [[1, 2], ...]')
    out = []
    for e in raw:
        pair = []
        for v in e:
            if isinstance(v, bool) or not isinstance(v, (int, str)) or v not in labels:
                fail(name, f"unknown node {v!r}", f"use one of {list(labels)}")
            pair.append(labels[v])
        out.append(tuple(pair))
    return out


def _check_supply_lines(red, blue, box, line_r, line_b):
    """Each swarm's coupling constraint bounds its mean x (red: at most x_line_red +
    mean(g_tilde); blue: at least x_line_blue - mean(g_tilde)); a bound outside the battlefield
    leaves no feasible position (NOTES.md erratum 5 for the signs)."""
    lim_r = line_r + float(np.mean(red.g_tilde))
    if lim_r < box[0]:
        fail("red.g_tilde", f"red's supply line keeps the swarm's mean x at most x_line_red + "
             f"mean(g_tilde) = {line_r:g} + {np.mean(red.g_tilde):g} = {lim_r:g}, left of the "
             f"battlefield (x_min = {box[0]:g}), so no position satisfies it",
             f"make the mean of red.g_tilde at least {box[0] - line_r:g} or move "
             "battlefield.x_line_red", InfeasibleError)
    lim_b = line_b - float(np.mean(blue.g_tilde))
    if lim_b > box[1]:
        fail("blue.g_tilde", f"blue's supply line keeps the swarm's mean x at least x_line_blue - "
             f"mean(g_tilde) = {line_b:g} - {np.mean(blue.g_tilde):g} = {lim_b:g}, right of the "
             f"battlefield (x_max = {box[1]:g}), so no position satisfies it",
             f"make the mean of blue.g_tilde at least {line_b - box[1]:g} or move "
             "battlefield.x_line_blue", InfeasibleError)


def build_usv(top) -> dict:
    """Build the USV confrontation's game, plants, graphs, initial state, disturbance and the
    :class:`jaxne.Scene` its figures draw (box, command centres, supply lines), reading the
    tables in the order the file lists them: battlefield, costs, red, blue, plant, graphs,
    disturbance."""
    game, (red, x_red), (blue, x_blue), box, lines = _read_game(top)
    plant = _read_plant(top.table("plant"))
    cg, gg = _read_graphs(top.table("graphs"), red.size, blue.size)
    dist = _read_disturbance(top.table("disturbance"), red.size + blue.size)
    roles = tuple(role for sw, x_sw in ((red, x_red), (blue, x_blue))
                  for role in ("intruder",) * sw.n_intruders + ("defender",) * (len(x_sw) - sw.n_intruders))
    line_r, line_b = lines
    scene = Scene(box=box, centres=(tuple(map(float, red.command_centre)),
                                    tuple(map(float, blue.command_centre))),
                  lines=((line_r, line_r + float(np.mean(red.g_tilde))),
                         (line_b, line_b - float(np.mean(blue.g_tilde)))),
                  coalition_names=("red", "blue"), heading=2, roles=roles)
    return dict(game=game, plants=plant, coalition_graphs=cg, global_graph=gg,
                x0=np.concatenate([x_red, x_blue]), disturbance=dist, scene=scene)


def _read_game(top):
    """``[battlefield]``, ``[costs]``, ``[red]``, ``[blue]``: the game, each swarm with its
    initial positions, the box and the two supply lines."""
    bf = top.table("battlefield")
    box = tuple(bf.get(k, float) for k in ("x_min", "x_max", "y_min", "y_max"))
    if not (box[0] < box[1] and box[2] < box[3]):
        fail("battlefield", f"x_min < x_max and y_min < y_max required, got {box}", "fix the box")
    line_r, line_b = bf.get("x_line_red", float), bf.get("x_line_blue", float)
    bf.done()
    costs = top.table("costs", required=False)
    target = costs.get("defender_target", str, "midpoint")
    if target not in ("midpoint", "printed"):
        fail("costs.defender_target", f"unknown choice {target!r}", "use 'midpoint' or 'printed'")
    costs.done()
    red_t, blue_t = top.table("red"), top.table("blue")
    red, x_red, as_red = _swarm(red_t, line_r)
    blue, x_blue, as_blue = _swarm(blue_t, line_b)
    for assign, t, other in ((as_red, red_t, blue), (as_blue, blue_t, red)):
        if np.any(assign < 1) or np.any(assign > other.n_intruders) or np.any(assign % 1):
            fail(f"{t.path}.assignments", f"must be enemy intruder numbers 1..{other.n_intruders}, got "
                 f"{assign.tolist()}", "assign each defender to an enemy intruder")
    red_t.done()
    blue_t.done()
    _check_supply_lines(red, blue, box, line_r, line_b)
    game = usv_confrontation_game(red, blue, box, defender_target=target)
    return game, (red, x_red), (blue, x_blue), box, (line_r, line_b)


def _read_plant(pl) -> USV3DOF:
    """``[plant]``: the USV with Table I's parameters (corrected or printed), overridden key by key."""
    model = pl.get("model", str)
    if model != "USV3DOF":
        fail("plant.model", f"unknown model {model!r}", "use 'USV3DOF'")
    table = pl.get("table", str, "corrected")
    if table not in ("corrected", "printed"):
        fail("plant.table", f"unknown choice {table!r}", "use 'corrected' (erratum 8) or 'printed'")
    mu = dict(TABLE_I if table == "corrected" else TABLE_I_PRINTED)
    mu_t = pl.table("mu", required=False)
    for k in USV_PARAM_NAMES:
        mu[k] = mu_t.get(k, float, mu[k])
    mu_t.done()
    known = dict(mass=pl.get("mass", float, 23.8), x_g=pl.get("x_g", float, 0.046),
                 I_z=pl.get("I_z", float, 1.76))
    check_usv_parameters(mu, **known, prefix="plant")
    plant = USV3DOF(mu, **known)
    pl.done()
    return plant


def _read_graphs(gr, m1: int, m2: int):
    """``[graphs]``: the two coalition graphs (undirected, connected) and the global digraph
    (strongly connected), under the arrow convention the file names (erratum 4)."""
    conv = gr.get("arrow_convention", str, "receiver-listens")
    if conv not in ("receiver-listens", "sender-listens"):
        fail("graphs.arrow_convention", f"unknown choice {conv!r}",
             "use 'receiver-listens' (p -> q: q listens to p) or 'sender-listens'")
    local = lambda m: {k: k - 1 for k in range(1, m + 1)}
    cg = [Graph.from_edges(m1, _edges(gr, "red", local(m1), False), directed=False, name="graphs.red"),
          Graph.from_edges(m2, _edges(gr, "blue", local(m2), False), directed=False, name="graphs.blue")]
    labels = {f"R{k + 1}": k for k in range(m1)} | {f"B{k + 1}": m1 + k for k in range(m2)}
    arrows = _edges(gr, "global", labels, True)
    if conv == "sender-listens":
        arrows = [(q, p) for p, q in arrows]
    gg = Graph.from_edges(m1 + m2, arrows, directed=True, name="graphs.global")
    gr.done()
    cg[0].require_connected("graphs.red")
    cg[1].require_connected("graphs.blue")
    gg.require_strongly_connected("graphs.global")
    return cg, gg


def _read_disturbance(dt, n: int):
    """``[disturbance]``: the paper's, none, or sinusoids / square waves of given amplitude and
    frequency per coordinate."""
    kind = dt.get("kind", str)
    if kind == "paper":
        dist = Sinusoids.paper(n)
    elif kind == "none":
        dist = NoDisturbance(n, 3)
    elif kind in ("sinusoid", "square"):
        amp = dt.get("amplitude", ("array", (3,)))
        freq = dt.get("frequency", ("array", (3,)))
        A, W = np.broadcast_to(amp, (n, 3)), np.broadcast_to(freq, (n, 3))
        host = lambda a: cast(Array, a)  # numpy arrays in the fields typed jax.Array
        dist = (Sinusoids(host(A[..., None]), host(W[..., None]), host(np.zeros((n, 3, 1))))
                if kind == "sinusoid" else SquareWaves(host(A), host(W), host(np.zeros((n, 3)))))
    else:
        fail("disturbance.kind", f"unknown kind {kind!r}", "use 'paper', 'none', 'sinusoid' or 'square'")
    dt.done()
    return dist
