"""EL plants: regressor identity, skew symmetry, positive inertia, USV body-frame equivalence."""

import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import examples
from hypothesis import given, settings
from hypothesis import strategies as st

from jaxne.plants import TABLE_I, TABLE_I_PRINTED, USV3DOF, TwoLinkArm
from jaxne.plants.usv import rotation

PLANTS = [USV3DOF(), USV3DOF(TABLE_I_PRINTED), TwoLinkArm()]
vec = st.lists(st.floats(-3, 3), min_size=3, max_size=3)


def _draw(plant, *vs):
    return [jnp.asarray(v[: plant.dof]) for v in vs]


@pytest.mark.parametrize("plant", PLANTS, ids=["usv", "usv-printed", "arm"])
@settings(max_examples=examples(40), deadline=None)
@given(x=vec, xd=vec, yh=vec, yt=vec)
def test_regressor_reproduces_expression(plant, x, xd, yh, yt):
    x, xd, yh, yt = _draw(plant, x, xd, yh, yt)
    Ups, known = plant.regressor(x, xd, yh, yt)
    mu = plant.mu
    expr = plant.inertia(x, mu) @ yh + plant.coriolis(x, xd, mu) @ yt + plant.d_term(x, xd, yt, mu)
    assert np.allclose(Ups @ plant.mu_vector() + known, expr, atol=1e-10)
    # affine in mu: the same regressor holds at any other parameter vector
    other = plant.mu_vector() * 1.7 + 0.3
    assert np.allclose(Ups @ other + known, plant.expression(x, xd, yh, yt, other), atol=1e-9)


@pytest.mark.parametrize("plant", PLANTS, ids=["usv", "usv-printed", "arm"])
@settings(max_examples=examples(40), deadline=None)
@given(x=vec, xd=vec, w=vec)
def test_Edot_minus_2C_is_skew_and_E_positive(plant, x, xd, w):
    x, xd, w = _draw(plant, x, xd, w)
    mu = plant.mu
    E = plant.inertia(x, mu)
    Edot = jax.jvp(lambda y: plant.inertia(y, mu), (x,), (xd,))[1]
    S = Edot - 2 * plant.coriolis(x, xd, mu)
    assert np.allclose(S, -S.T, atol=1e-10)
    assert np.allclose(E, E.T, atol=1e-12) and np.linalg.eigvalsh(E).min() > 0


@settings(max_examples=examples(40), deadline=None)
@given(x=vec, nu=vec, tau=vec, d=vec)
def test_usv_el_form_matches_body_frame_model(x, nu, tau, d):
    plant = USV3DOF()
    x, nu, tau, d = map(jnp.asarray, (x, nu, tau, d))
    P = rotation(x[2])
    xd = P @ nu
    xdd = plant.acceleration(x, xd, P @ tau, d)
    nud = plant.body_acceleration(nu, tau, d)
    # xdd = Psi nu' + Psi' nu, Psi' = phidot dPsi/dphi, phidot = nu[2]
    Pdot = jax.jacfwd(rotation)(x[2]) * nu[2]
    assert np.allclose(xdd, P @ nud + Pdot @ nu, atol=1e-10)


def test_table_I_errata():
    M = USV3DOF().mass_matrix(USV3DOF().mu)
    assert np.isclose(M[1, 2], 1.0948) and np.isclose(M[2, 1], 1.0948)  # erratum 1
    assert TABLE_I["N_theta"] == -1.9 and TABLE_I_PRINTED["N_theta"] == 1.9  # erratum 8
    # physical yaw damping with erratum 8: Phi's yaw-sway block is positive definite
    Phi = USV3DOF().damping_matrix(USV3DOF().mu)
    assert np.linalg.eigvalsh(0.5 * (Phi + Phi.T)).min() > 0
    Phi_p = USV3DOF(TABLE_I_PRINTED).damping_matrix(USV3DOF(TABLE_I_PRINTED).mu)
    assert np.linalg.eigvalsh(0.5 * (Phi_p + Phi_p.T)).min() < 0


def test_bad_usv_parameters_named():
    from jaxne.errors import ValidationError
    with pytest.raises(ValidationError, match="mu: USV parameters missing"):
        USV3DOF({"X_rho": 1.0})


@pytest.mark.parametrize("r", [1, 2, 3, 4])
def test_small_solve_matches_linalg(r):
    from jaxne.plants.base import small_solve

    rng = np.random.default_rng(r)
    A = rng.normal(size=(r, r)) + 3 * np.eye(r)
    b = rng.normal(size=r)
    assert np.allclose(small_solve(jnp.asarray(A), jnp.asarray(b)), np.linalg.solve(A, b), atol=1e-12)


def test_controller_vjp_form_equals_explicit_regressor():
    """u and mu_hat' from the pullback equal Upsilon mu_hat + known and -Upsilon^T e."""
    from jaxne.dynamics.controller import adaptive_el_controller

    plant = USV3DOF()
    rng = np.random.default_rng(0)
    x, xd, eta, th, dth = (jnp.asarray(rng.normal(size=3)) for _ in range(5))
    mu_hat = jnp.asarray(rng.normal(size=10))
    u, dmu, dd, e = adaptive_el_controller(plant, x, xd, eta, th, dth, mu_hat, 0.7, 3.0, jnp.sign, 1.0)
    ups, known = plant.regressor(x, xd, dth - xd + th, th - (x - eta))
    assert np.allclose(u, ups @ mu_hat + known - 3.0 * e - 0.7 * jnp.sign(e), atol=1e-10)
    assert np.allclose(dmu, -ups.T @ e, atol=1e-10)


@pytest.mark.parametrize("plant", PLANTS[:2], ids=["usv", "usv-printed"])
@settings(max_examples=examples(60), deadline=None)
@given(x=vec, xd=vec, yh=vec, yt=vec, d=vec)
def test_usv_matrix_free_forms_equal_the_generic_el_formulas(plant, x, xd, yh, yt, d):
    from jaxne.plants import ELPlant

    x, xd, yh, yt, d = map(jnp.asarray, (x, xd, yh, yt, d))
    for mu_vec in (plant.mu_vector(), plant.mu_vector() * 0.6 - 0.2):
        fast = plant.expression(x, xd, yh, yt, mu_vec)
        assert np.allclose(fast, ELPlant.expression(plant, x, xd, yh, yt, mu_vec), atol=1e-10)
    assert np.allclose(plant.acceleration(x, xd, yh, d), ELPlant.acceleration(plant, x, xd, yh, d),
                       atol=1e-10)


def test_usv_parameters_must_be_physical():
    """A negative mass passes the inertia check when the added mass keeps M positive definite
    (m - X_rhodot = -5 + 30 > 0): each physical condition is checked by name instead."""
    from jaxne.errors import ValidationError
    from jaxne.scenarios import load

    heavy = {**TABLE_I, "X_rhodot": -30.0, "Y_deltadot": -40.0}
    assert min(-5.0 - heavy["X_rhodot"], -5.0 - heavy["Y_deltadot"]) > 0  # m11, m22 of M at mass -5
    for kw, match in ((dict(mu=heavy, mass=-5.0), r"^mass: must be positive, got -5.0 kg"),
                      (dict(I_z=-1.0), r"^I_z: must exceed mass \* x_g\^2 = 0.05036"),
                      (dict(I_z=0.04), r"^I_z: must exceed"),
                      (dict(mass=float("nan")), r"^mass: must be a finite number, got nan"),
                      (dict(mu={**TABLE_I, "Y_deltadot": 10.0}), r"^mu\['Y_deltadot'\]: must be <= 0 \(the added "
                                                                 r"mass -Y_deltadot is positive\), got 10.0"),
                      (dict(mu={**TABLE_I, "X_rho": float("inf")}), r"^mu\['X_rho'\]: must be finite"),
                      (dict(mu={**TABLE_I, "Y_thetadot": -40.0}), r"^mu: the mass matrix M .* is not positive "
                                                                  r"definite")):
        with pytest.raises(ValidationError, match=match):
            USV3DOF(**kw)
    for key, value, field in (("plant.mass", -5.0, "plant.mass"), ("plant.mu.N_thetadot", 2.0, "plant.mu.N_thetadot"),
                              ("plant.I_z", 0.0, "plant.I_z")):
        with pytest.raises(ValidationError, match=rf"^{re.escape(field)}: must"):
            load("usv-monotone", {key: value})
    USV3DOF(TABLE_I_PRINTED)  # erratum 8's printed (negative) yaw damping stays reachable
