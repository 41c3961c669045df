"""The USV swarm confrontation as a coalition game (Section V-B, V-C; CostFunctionRed/Blue).

Two swarms (coalition 0 = red, 1 = blue), each with intruders then defenders. Actions are
``x_ij = (x, y, phi)``. Intruder ``k`` of swarm ``i1`` against swarm ``i2``:

- ``J1_iv = ||p_k - p_trg(i2)||^2`` (attack the enemy command centre),
- ``J2_iv = -sum_{q in V_i2} ||p_k - p_q||^2`` (avoid every enemy USV; concave, NOTES.md 7),
- ``J3_iv = (phi_k - phi_tilde_k)^2`` (attack angle),
- ``J4_iv = ||p_k - mean_{intruders of i1} p - Delta_k||^2`` (formation).

Defender ``k`` of ``i1`` assigned to intruder ``l`` of ``i2``:

- ``J1_df = ||p_k - (p_l + p_trg(i1)) / 2||^2`` (between intruder and own centre; NOTES.md
  erratum 2: the printed ``(p_l - p_trg)/2`` is kept as ``defender_target = "printed"``, and
  the printed ``y_{i2k}`` is read as ``y_{i1k}``),
- ``J2_df = ||p_k - p_l||^2``, ``J3_df = (phi_k + phi_l)^2``,
- ``J4_df = ||p_k - mean_{defenders of i1} p - Delta_k||^2``,
- ``J5_df = ||mean_{defenders of i1} p - p_trg(i1)||^2``.

Each agent's cost is its weighted sum (weights ``l_hat``). Local constraints: the battlefield
box (LocalConstraints); coupling: the supply lines (CoupledConstraints) with
``g_1j = g_tilde_1j + x_line_R`` and ``g_2j = g_tilde_2j - x_line_B`` (NOTES.md erratum 5).
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._game import CoalitionGame

__all__ = ["SwarmCost", "SwarmSpec", "USVConfrontationCost", "usv_confrontation_game"]


@dataclasses.dataclass(frozen=True)
class SwarmSpec:
    """One swarm: ``n_intruders`` intruders first, then defenders.

    ``intruder_weights`` ``(n_iv, 4)``, ``defender_weights`` ``(n_df, 5)``, ``delta`` ``(m, 2)``,
    ``attack_angles`` ``(n_iv,)`` radians, ``assignments`` ``(n_df,)`` enemy intruder indices,
    ``g_tilde`` ``(m,)`` supply distances, ``command_centre`` ``(2,)``, ``supply_line`` (x).
    """

    n_intruders: int
    intruder_weights: np.ndarray
    defender_weights: np.ndarray
    delta: np.ndarray
    attack_angles: np.ndarray
    assignments: np.ndarray
    g_tilde: np.ndarray
    command_centre: np.ndarray
    supply_line: float

    @property
    def size(self) -> int:
        """Number of USVs in the swarm (intruders first, then defenders)."""
        return len(self.delta)


class SwarmCost(eqx.Module):
    """One swarm's cost data as arrays (weights, offsets, angles, centre) with its static layout."""

    intruder_weights: Float[Array, "n_iv 4"]
    defender_weights: Float[Array, "n_df 5"]
    delta: Float[Array, "m 2"]
    attack_angles: Float[Array, " n_iv"]
    command_centre: Float[Array, " 2"]
    n_intruders: int = eqx.field(static=True)
    assignments: tuple[int, ...] = eqx.field(static=True)

    @classmethod
    def from_spec(cls, sw: SwarmSpec) -> SwarmCost:
        """The arrays of a :class:`SwarmSpec`."""
        f = lambda a: jax.device_put(np.asarray(a, dtype=float))  # no copy program per shape
        return cls(f(sw.intruder_weights), f(sw.defender_weights), f(sw.delta), f(sw.attack_angles),
                   f(sw.command_centre), int(sw.n_intruders), tuple(int(k) for k in sw.assignments))

    @property
    def size(self) -> int:
        """Number of USVs in the swarm."""
        return int(self.delta.shape[0])


class USVConfrontationCost(eqx.Module):
    """``J(x) -> (n,)`` of the confrontation (module docstring), a pytree: two loads of the same
    scenario (or scenarios that differ only in weights) share every compiled function."""

    red: SwarmCost
    blue: SwarmCost
    midpoint: bool = eqx.field(static=True)

    def __call__(self, x: Float[Array, "n 3"]) -> Float[Array, " n"]:
        p, phi = x[:, :2], x[:, 2]
        swarms = (self.red, self.blue)
        starts = (0, self.red.size)
        out = []
        for i, sw in enumerate(swarms):
            other = swarms[1 - i]
            o0, own0 = starts[1 - i], starts[i]
            enemy = p[o0:o0 + other.size]
            iv = p[own0:own0 + sw.n_intruders]
            df = p[own0 + sw.n_intruders:own0 + sw.size]
            trg_own, trg_other = sw.command_centre, other.command_centre
            for k in range(sw.size):
                a = own0 + k
                if k < sw.n_intruders:
                    w = sw.intruder_weights[k]
                    terms = (jnp.sum((p[a] - trg_other) ** 2),
                             -jnp.sum((p[a] - enemy) ** 2),
                             (phi[a] - sw.attack_angles[k]) ** 2,
                             jnp.sum((p[a] - iv.mean(0) - sw.delta[k]) ** 2))
                else:
                    kd = k - sw.n_intruders
                    w = sw.defender_weights[kd]
                    tgt = o0 + sw.assignments[kd]
                    aim = (p[tgt] + trg_own) / 2 if self.midpoint else (p[tgt] - trg_own) / 2
                    terms = (jnp.sum((p[a] - aim) ** 2),
                             jnp.sum((p[a] - p[tgt]) ** 2),
                             (phi[a] + phi[tgt]) ** 2,
                             jnp.sum((p[a] - df.mean(0) - sw.delta[k]) ** 2),
                             jnp.sum((df.mean(0) - trg_own) ** 2))
                out.append(sum(w[j] * t for j, t in enumerate(terms)))
        return jnp.stack(out)


def usv_confrontation_game(red: SwarmSpec, blue: SwarmSpec, box: tuple[float, float, float, float],
                           *, defender_target: str = "midpoint") -> CoalitionGame:
    """Build the confrontation game; ``box = (x_min, x_max, y_min, y_max)``."""
    sizes = [red.size, blue.size]
    n = sum(sizes)
    cost = USVConfrontationCost(SwarmCost.from_spec(red), SwarmCost.from_spec(blue),
                                defender_target == "midpoint")

    x_min, x_max, y_min, y_max = box
    B = np.array([[1.0, 0, 0], [0, 1.0, 0], [-1.0, 0, 0], [0, -1.0, 0]])
    local_A = np.broadcast_to(B, (n, 4, 3)).copy()
    local_b = np.broadcast_to([x_max, y_max, -x_min, -y_min], (n, 4)).copy()
    G = np.zeros((n, 1, 3))
    g = np.zeros((n, 1))
    G[: sizes[0], 0, 0] = 1.0
    g[: sizes[0], 0] = red.g_tilde + red.supply_line
    G[sizes[0]:, 0, 0] = -1.0
    g[sizes[0]:, 0] = blue.g_tilde - blue.supply_line
    names = [f"red{k + 1}" for k in range(sizes[0])] + [f"blue{k + 1}" for k in range(sizes[1])]
    return CoalitionGame([list(range(sizes[0])), list(range(sizes[0], n))], cost, local_A, local_b,
                         G, g, names=names)
