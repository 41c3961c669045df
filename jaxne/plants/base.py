"""The Euler-Lagrange plant interface (EL_Sys) and its autodiff regressor (Lemma 2(3)).

A plant is ``E(x) xdd + C(x, xd) xd + D = S(x) (u_phys + d)`` where ``D`` is the plant's
``d_term(x, xd, y)`` evaluated at ``y = xd`` (gravity ``D(x)`` for an arm, which ignores
``y``; damping ``D(x) y`` for the USV, NOTES.md) and ``S(x)`` maps physical inputs and
disturbances into EL coordinates (the USV's rotation ``Psi``; the identity for an arm).

Lemma 2(3): ``E yhat + C ytilde + d_term(x, xd, ytilde)`` is affine in the unknown parameters
``mu``. The regressor ``Upsilon`` is its Jacobian in ``mu``, taken by ``jax.jacfwd`` (never
written by hand), and ``known`` is its value at ``mu = 0`` (the part from known constants such
as the USV's mass), so that ``expression = Upsilon mu + known`` exactly.

What a plant's numbers mean (for result files, never for the computation): class attributes
``coordinates``, ``units``, ``force_units``, ``input_units`` and ``parameter_units`` name the
generalised coordinates and give their units; :meth:`ELPlant.labels` fills in what a plant
leaves undeclared. They are class attributes, not pytree fields, so no jitted computation sees
them.
"""

from __future__ import annotations

import abc
import dataclasses
from typing import ClassVar

import equinox as eqx
import jax
import jax.core
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree
from jaxtyping import Array, ArrayLike, Float

__all__ = ["ELPlant", "PlantLabels", "inertia_defects", "small_solve", "stacked_inertias"]


@dataclasses.dataclass(frozen=True)
class PlantLabels:
    """The names and units of a plant's numbers (:meth:`ELPlant.labels`), as result files
    write them. Units are UDUNITS strings (what CF files use: ``"m"``, ``"rad"``, ``"N m"``,
    ``"kg m2 s-1"``); ``"1"`` is a pure number.

    - ``coordinates``, ``units``: the name and unit of each of the ``r`` generalised coordinates;
    - ``force_units``: the unit of each entry of a generalised force (the EL-coordinate input
      ``u``, and the disturbance bound ``d_hat``);
    - ``input_units``: the unit of each entry of the physical input ``tau``
      (:meth:`ELPlant.physical_input`);
    - ``parameter_names``, ``parameter_units``: each entry of ``mu`` (``mu_hat``'s columns);
    - ``undeclared``: the declarations the plant's class left out (filled with ``x[k]`` and
      ``"1"``), e.g. ``("units", "parameter_units")``; empty when it declares all.
    """

    plant: str
    coordinates: tuple[str, ...]
    units: tuple[str, ...]
    force_units: tuple[str, ...]
    input_units: tuple[str, ...]
    parameter_names: tuple[str, ...]
    parameter_units: tuple[str, ...]
    undeclared: tuple[str, ...] = ()


def _label_tuple(cls_name: str, attr: str, value, size: int, what: str) -> tuple[str, ...]:
    """``value`` as a tuple of ``size`` non-empty strings, or a ValidationError naming
    ``Class.attr``. Commas are refused in units: a file lists per-coordinate units with them."""
    from ..errors import fail

    where = f"{cls_name}.{attr}"
    if isinstance(value, str) or not isinstance(value, (tuple, list)):
        fail(where, f"must be a tuple of strings, one per {what} ({size}), got {value!r}",
             f"declare a tuple, e.g. {attr} = ('q1', 'q2') for two {what}s")
    if len(value) != size or not all(isinstance(v, str) and v.strip() and v == v.strip()
                                      for v in value):
        fail(where, f"must hold one non-empty string per {what} ({size}), got {tuple(value)!r}",
             f"give one name or unit per {what}")
    if attr != "coordinates" and any("," in v for v in value):
        fail(where, f"a unit may not contain a comma, got {tuple(value)!r}",
             "write one UDUNITS string per entry, e.g. 'N m', 'kg m2 s-1'")
    if attr == "coordinates" and len(set(value)) != size:
        fail(where, f"names must be distinct, got {tuple(value)!r}", "name each coordinate once")
    return tuple(value)


def small_solve(A: Float[Array, "r r"], b: Float[Array, " r"]) -> Float[Array, " r"]:
    """``A^{-1} b`` by Cramer's rule for ``r <= 3`` (much cheaper than a LAPACK call per agent
    on a CPU under vmap), ``jnp.linalg.solve`` otherwise."""
    r = A.shape[0]
    if r == 1:
        return b / A[0, 0]
    if r == 2:
        det = A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]
        return jnp.array([A[1, 1] * b[0] - A[0, 1] * b[1], A[0, 0] * b[1] - A[1, 0] * b[0]]) / det
    if r == 3:
        c0, c1, c2 = A[:, 0], A[:, 1], A[:, 2]
        det = jnp.dot(c0, jnp.cross(c1, c2))
        return jnp.array([jnp.dot(b, jnp.cross(c1, c2)), jnp.dot(c0, jnp.cross(b, c2)),
                          jnp.dot(c0, jnp.cross(c1, b))]) / det
    return jnp.linalg.solve(A, b)


class ELPlant(eqx.Module):
    """Abstract EL plant with true parameters ``mu`` (a pytree of scalars).

    Subclasses implement :meth:`inertia`, :meth:`coriolis`, :meth:`d_term` and may override
    :meth:`input_map`. Everything is per agent (one ``r``-vector ``x``); the closed loop vmaps.

    A subclass may declare, as class attributes, what its numbers mean (result files write
    them; nothing computed depends on them): ``coordinates`` (a name per generalised
    coordinate, e.g. ``("x", "y", "psi")``), ``units`` (a UDUNITS unit per coordinate, e.g.
    ``("m", "m", "rad")``), ``force_units`` (per entry of a generalised force, e.g.
    ``("N", "N", "N m")``), ``input_units`` (per entry of :meth:`physical_input`; default
    ``force_units``) and ``parameter_units`` (a dict: ``mu``'s name -> unit). Left out, the
    coordinates are ``x[0]``, ``x[1]``, ... and every unit is ``"1"`` (the files say the plant
    declared none). They are checked when a plant is made.
    """

    mu: dict

    coordinates: ClassVar[tuple[str, ...] | None] = None
    units: ClassVar[tuple[str, ...] | None] = None
    force_units: ClassVar[tuple[str, ...] | None] = None
    input_units: ClassVar[tuple[str, ...] | None] = None
    parameter_units: ClassVar[dict | None] = None

    def __check_init__(self):
        """The declared names and units fit the plant (:meth:`labels`), its parameters are
        finite, and it has no integer field that jaxne would stack into an array
        (:func:`_check_fields`)."""
        _check_fields(self)
        self.labels()

    def labels(self) -> PlantLabels:
        """The names and units of this plant's numbers (:class:`PlantLabels`): its class's
        declarations, checked against ``dof`` and ``mu``, with ``x[k]`` and ``"1"`` for what it
        leaves out. Raises :class:`jaxne.errors.ValidationError` naming ``Class.attribute``."""
        from ..errors import fail

        cls, r, names = type(self), int(self.dof), self.param_names
        undeclared = tuple(a for a in ("coordinates", "units", "force_units", "parameter_units")
                           if getattr(cls, a) is None)
        if cls.input_units is None and cls.force_units is None:
            undeclared += ("input_units",)
        pick = lambda attr, default, what: _label_tuple(cls.__name__, attr, default if getattr(
            cls, attr) is None else getattr(cls, attr), r, what)
        coords = pick("coordinates", tuple(f"x[{k}]" for k in range(r)), "coordinate")
        units = pick("units", ("1",) * r, "coordinate")
        force = pick("force_units", ("1",) * r, "coordinate")
        inputs = force if cls.input_units is None else pick("input_units", force, "coordinate")
        pu = cls.parameter_units
        if pu is None:
            pu = dict.fromkeys(names, "1")
        if not isinstance(pu, dict) or set(pu) != set(names):
            got = sorted(pu) if isinstance(pu, dict) else pu
            fail(f"{cls.__name__}.parameter_units", f"must map every parameter {list(names)} to a "
                 f"unit, got {got!r}", "give one UDUNITS unit per key of mu, e.g. {'mass': 'kg'}")
        params = _label_tuple(cls.__name__, "parameter_units", tuple(pu[k] for k in names),
                              len(names), "parameter")
        return PlantLabels(cls.__name__, coords, units, force, inputs, names, params, undeclared)

    @property
    @abc.abstractmethod
    def dof(self) -> int:
        """``r``, the number of generalised coordinates."""

    @abc.abstractmethod
    def inertia(self, x: Float[Array, " r"], mu: dict) -> Float[Array, "r r"]:
        """``E(x)``, symmetric positive definite."""

    @abc.abstractmethod
    def coriolis(self, x: Float[Array, " r"], xd: Float[Array, " r"], mu: dict) -> Float[Array, "r r"]:
        """``C(x, xd)`` with ``dE/dt - 2C`` skew-symmetric."""

    @abc.abstractmethod
    def d_term(self, x: Float[Array, " r"], xd: Float[Array, " r"], y: Float[Array, " r"],
               mu: dict) -> Float[Array, " r"]:
        """The ``D`` term of (EL_Sys) as it enters the regressor with ``ytilde = y``."""

    def input_map(self, x: Float[Array, " r"]) -> Float[Array, "r r"]:
        """``S(x)``: physical input and disturbance to EL coordinates (identity by default)."""
        return jnp.eye(self.dof)

    def physical_input(self, x: Float[Array, " r"], u: Float[Array, " r"],
                       frame=None) -> Float[Array, " r"]:
        """``S(x)^{-1} u``: an EL-coordinate input in the plant's own input coordinates (what
        actuator limits bound, :class:`jaxne.Actuators`); its inverse is ``S(x) tau``."""
        return small_solve(self.input_map(x), u)

    def frame(self, x: Float[Array, " r"]):
        """What :meth:`regressor`, :meth:`acceleration` and :meth:`physical_input` compute from
        the configuration alone and share (the USV's heading sine and cosine), or ``None`` (the
        default). The closed loop computes it once per evaluation and passes it to them as
        ``frame``; given ``None``, a plant's methods compute it themselves."""
        return None

    def parameters_valid(self, mu: dict):
        """Whether parameters ``mu`` (entries of any common shape) describe a physical plant:
        ``True`` by default; a plant whose parameters are coupled (the two-link arm's
        ``p1 p2 - p2^2 - p3^2 > 0``) says so, and Monte Carlo draws only valid plants."""
        return jnp.all(jnp.stack([jnp.isfinite(v) for v in jax.tree.leaves(mu)]), axis=0)

    # ------------------------------------------------------------------ derived
    @property
    def param_names(self) -> tuple[str, ...]:
        """Names of the entries of the flat parameter vector (and of ``mu_hat``'s columns):
        the keys of ``mu`` in sorted order, as ``ravel_pytree`` lays out a dict."""
        return tuple(sorted(self.mu))

    @property
    def num_params(self) -> int:
        """``v``, the length of the flattened parameter vector."""
        return int(ravel_pytree(self.mu)[0].shape[0])

    def mu_vector(self) -> Float[Array, " v"]:
        """The true parameters as a flat vector (order of ``ravel_pytree``)."""
        return ravel_pytree(self.mu)[0]

    def expression(self, x, xd, yhat, ytilde, mu_vec):
        """``E(x) yhat + C(x, xd) ytilde + d_term(x, xd, ytilde)`` at flat parameters ``mu_vec``."""
        mu = ravel_pytree(self.mu)[1](mu_vec)
        return self.inertia(x, mu) @ yhat + self.coriolis(x, xd, mu) @ ytilde + self.d_term(
            x, xd, ytilde, mu)

    def regressor(self, x: Float[Array, " r"], xd: Float[Array, " r"], yhat: Float[Array, " r"],
                  ytilde: Float[Array, " r"], frame=None) -> tuple[Float[Array, "r v"], Float[Array, " r"]]:
        """``(Upsilon, known)`` with ``E yhat + C ytilde + D = Upsilon mu + known`` (Lemma 2(3)).

        By autodiff here; a plant may write its own out (the USV, the two-link arm), and the
        closed loop then uses it instead of differentiating :meth:`expression`."""
        zero = jnp.zeros_like(self.mu_vector())
        f = lambda m: self.expression(x, xd, yhat, ytilde, m)
        known, Ups = jax.linearize(f, zero)
        return jax.vmap(Ups, out_axes=1)(jnp.eye(zero.shape[0], dtype=zero.dtype)), known

    def acceleration(self, x: Float[Array, " r"], xd: Float[Array, " r"], u: Float[Array, " r"],
                     d: Float[Array, " r"], frame=None) -> Float[Array, " r"]:
        """``xdd`` from (EL_Sys) with EL-coordinate input ``u`` and physical disturbance ``d``."""
        mu = self.mu
        rhs = u + self.input_map(x) @ d - self.coriolis(x, xd, mu) @ xd - self.d_term(x, xd, xd, mu)
        return small_solve(self.inertia(x, mu), rhs)


def _check_fields(plant: ELPlant) -> None:
    """Refuse a plant with a non-static ``int`` or ``bool`` field, or concrete non-finite
    parameters ``mu``, naming the field and the fix. jaxne stacks a plant's pytree leaves over
    the agents (and vmaps over them), so a field ``dof: int = 2`` becomes an array there and
    ``if dof != r`` or ``jnp.eye(dof)`` fail deep inside the loop; a NaN parameter passes the
    inertia check when it is not in ``E``. Tracers (a plant made inside ``jit``) are not read."""
    from ..errors import fail

    cls = type(plant).__name__
    for f in dataclasses.fields(plant):
        v = getattr(plant, f.name, None)
        if f.metadata.get("static") or f.name == "mu":
            continue
        if isinstance(v, (bool, int, np.bool_, np.integer)):
            fail(f"{cls}.{f.name}", f"is a non-static {type(v).__name__} field ({v!r}): jaxne stacks "
                 "a plant's fields over the agents and vmaps over them, so it would be an array "
                 f"there (`if {f.name} != r` and `jnp.eye({f.name})` fail)",
                 f"declare it `{f.name}: {type(v).__name__} = eqx.field(static=True)` (or make it a "
                 "property or a class attribute)")
    mu = plant.mu if isinstance(plant.mu, dict) else {}
    for k, v in mu.items():
        if isinstance(v, jax.core.Tracer):
            continue
        a = np.asarray(v)
        if a.dtype.kind in "biufc" and not np.all(np.isfinite(a)):
            fail(f"{cls}.mu[{k!r}]", f"must be finite, got {a.tolist()!r} (a non-finite parameter "
                 "makes the plant's E, C or D non-finite, and NaN passes every `<= 0` check)",
                 "give a finite value")


# ---------------------------------------------------------------------- the inertia rule
def inertia_defects(E: Float[ArrayLike, "*batch r r"]) -> tuple[np.ndarray, np.ndarray]:
    """``(defective, margin)`` for inertia matrices ``E`` (any leading axes; host numpy): the
    smallest eigenvalue of each one's symmetric part ``(E + E^T) / 2``, and where it is ``<= 0``.

    The one rule for :meth:`ELPlant.inertia`'s promise, ``E(x)`` symmetric positive definite
    (a defective ``E`` has no inverse, or a negative kinetic energy), used by every check of a
    plant: :meth:`jaxne.dynamics.ClosedLoop.check_inertia` (the plants at ``x0``), Monte Carlo's
    sampled plants, and :func:`jaxne.plants.usv.check_usv_parameters` (the USV's ``M``: ``E =
    Psi M Psi^T`` has the same eigenvalues). A non-finite ``E`` (a ``NaN`` parameter) is
    defective, with a ``NaN`` margin (``NaN <= 0`` is false, and ``eigvalsh`` of a matrix with a
    ``NaN`` may raise or return finite numbers).
    """
    E = np.asarray(E)
    finite = np.all(np.isfinite(E), axis=(-2, -1))
    E = np.where(finite[..., None, None], E, 1.0)  # eigvalsh only of finite matrices
    margin = np.linalg.eigvalsh(0.5 * (E + np.swapaxes(E, -1, -2))).min(axis=-1)
    margin = np.where(finite, margin, np.nan)
    return ~finite | (margin <= 0), margin


@eqx.filter_jit
def stacked_inertias(plant: ELPlant, x: Float[Array, "n r"]) -> Float[Array, "n r r"]:
    """``E(x_a)`` of every agent's plant at its true parameters, for a plant stacked over agents
    on axis 0 (:func:`jaxne.dynamics.stack_plants`); one compiled call."""
    return jax.vmap(lambda p, xa: p.inertia(xa, p.mu))(plant, x)
