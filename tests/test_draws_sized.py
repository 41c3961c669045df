"""Monte Carlo's and tuning's draws sized to the plant (issue 32): the USV's defaults as they
were, an arm's and a 2.5 kg carriage's from their own inertia, every drawn plant's inertia kept
well away from singular, a [sampling] table (alias [montecarlo]) and --set sampling.KEY for
every MCConfig field, and the pre-study check that names the setting to change."""

import dataclasses
import pathlib

import jax
import numpy as np
import pytest

import jaxne
from jaxne.batch._draws import KEEP, plant_draws, sample_batch, sized_config
from jaxne.errors import ValidationError
from jaxne.montecarlo import MCConfig, draws_check
from jaxne.plants.base import stacked_inertias
from jaxne.scenarios import load
from jaxne.scenarios.settings import SAMPLING_FIELDS

ROOT = pathlib.Path(__file__).resolve().parents[1]
TINY = ROOT / "tests" / "data" / "tiny.toml"
ARMS = ROOT / "examples" / "custom_game.toml"  # two-link arms, no sampling of its own
GANTRY = ROOT / "examples" / "gantry.toml"


def test_the_usv_keeps_todays_defaults_exactly():
    for name in ("usv-monotone", TINY):
        pr = load(name)
        cfg = sized_config(pr)
        fields = {k: getattr(cfg, k) for k in SAMPLING_FIELDS}
        assert fields == {k: default for k, (_, default) in SAMPLING_FIELDS.items()}
        assert cfg == sized_config(pr, MCConfig())  # same numbers, bit for bit
        assert type(cfg.amplitude) is float and cfg.amplitude == 3.0 and cfg.mu_spread == 0.2


def test_an_arm_and_a_carriage_get_draws_of_their_own_size():
    arm, cart = plant_draws(load(ARMS)), plant_draws(load(GANTRY))
    assert (arm["amplitude"], arm["square_amplitude"], arm["noise_amplitude"]) == (0.0464, 0.00773, 0.00309)
    assert arm["mu_spread"] == 0.05 and arm["corners_keep"] >= KEEP
    assert (cart["amplitude"], cart["square_amplitude"], cart["noise_amplitude"]) == (0.222, 0.0369, 0.0148)
    assert cart["mu_spread"] == 0.2 and cart["inertia_scale"] == 2.5
    # the same acceleration as the ship's: amplitude / lambda_max(E) is the USV's ratio
    assert arm["amplitude"] / arm["inertia_scale"] == pytest.approx(3.0 / arm["reference_scale"], rel=2e-3)


def test_every_drawn_arm_keeps_half_its_smallest_inertia_eigenvalue():
    """The corner rule's promise on actual draws: 64 samples of the 24-arm problem's default
    draws, every agent's E(x0) keeps at least half the nominal smallest eigenvalue (the first
    release's +-20 % took it down to a tenth: nearly singular arms)."""
    pr = load(ROOT / "examples" / "sparse-arms.toml").replace(sampling=None)
    loop, y0 = pr.build()
    E0 = np.asarray(stacked_inertias(loop.plant, y0.x))
    low = np.linalg.eigvalsh(E0)[:, 0]
    for cfg, worst in ((sized_config(pr), KEEP), (MCConfig(mu_spread=0.2), 0.0)):
        _, mus = sample_batch(pr, jax.random.PRNGKey(0), range(64), 1.0, cfg)
        E = np.asarray(jax.vmap(lambda mu: stacked_inertias(loop.with_plant_parameters(mu).plant, y0.x))(mus))
        keep = (np.linalg.eigvalsh(E)[..., 0] / low).min()
        if worst:
            assert keep >= worst, keep
        else:
            assert keep < 0.3, keep  # the old default: far nearer singular


def test_fields_given_stay_as_given():
    sparse = load(ROOT / "examples" / "sparse-arms.toml")
    assert sparse.sampling.plant_sized == ()  # the example sets all four itself
    assert sized_config(sparse) is sparse.sampling
    cfg = sized_config(load(ARMS), MCConfig(amplitude=0.5))
    assert cfg.amplitude == 0.5 and cfg.square_amplitude == 0.00773 and cfg.mu_spread == 0.05
    assert "amplitude" not in cfg.plant_sized and "mu_spread" in cfg.plant_sized


def test_a_sampling_table_sets_every_field_and_montecarlo_is_its_alias(tmp_path):
    values = {"amplitude": 0.5, "max_frequency": 2.0, "components": 3, "square_amplitude": 0.1,
              "square_max_frequency": 0.25, "noise_amplitude": 0.05, "noise_interval": 0.5,
              "mu_spread": 0.1}
    assert set(values) == set(SAMPLING_FIELDS)
    for table in ("sampling", "montecarlo"):
        pr = load(GANTRY, {f"{table}.{k}": v for k, v in values.items()})
        assert {k: getattr(pr.sampling, k) for k in values} == values and pr.sampling.plant_sized == ()
    text = GANTRY.read_text().replace('build = "gantry.py', f'build = "{GANTRY.parent}/gantry.py')
    f = tmp_path / "g.toml"
    f.write_text(text + "\n[montecarlo]\nmu_spread = 0.05\n")
    pr = load(f)
    assert pr.sampling.mu_spread == 0.05 and "amplitude" in pr.sampling.plant_sized
    assert sized_config(pr).amplitude == 0.222
    cases = [({"sampling.mu_spread": 1.5}, r"sampling.mu_spread: must be .* in \[0, 1\).*Fix: set "
                                           r"sampling.mu_spread to a value in \[0, 1\)"),
             ({"sampling.amplitud": 1.0}, "sampling.amplitud: unknown key"),
             ({"sampling.components": 1.5}, "sampling.components: expected an integer"),
             ({"sampling.noise_interval": 0.0}, "sampling.noise_interval"),
             ({"sampling.mu_spread": 0.1, "montecarlo.amplitude": 1.0}, "both .sampling. and its alias")]
    for overrides, match in cases:
        with pytest.raises(ValidationError, match=match):
            load(GANTRY, overrides)


def test_the_draws_check_names_the_setting_not_jaxne_run():
    cfg = sized_config(load(ARMS))
    ok = draws_check([True] * 4, cfg)
    assert ok == {"samples": 4, "non_finite": 0, "message": None}
    bad = draws_check([True, False, False, True], cfg)
    assert bad["non_finite"] == 2 and "samples [1, 2]" in bad["message"]
    assert "sampling.mu_spread=0.025" in bad["message"] and "sampling.amplitude=0.0232" in bad["message"]
    assert "sized to the plant" in bad["message"] and "try jaxne run" not in bad["message"]


@pytest.mark.slow
def test_montecarlo_on_a_carriage_is_finite_on_every_default_draw(tmp_path):
    """A 2.5 kg carriage (examples/gantry.py) on its default draws: the problem's gains stay
    finite on every draw, and the summary records the sizes and the check."""
    import json

    from jaxne.cli import main

    assert main(["montecarlo", str(GANTRY), "--samples", "4", "--chunk", "4", "--t1", "2",
                 "--out", str(tmp_path), "--quiet"]) == 0
    summary = json.loads((tmp_path / "montecarlo_summary.json").read_text())
    assert summary["stats"]["non_finite"] == 0 and summary["draws_check"]["non_finite"] == 0
    assert summary["mc_config"]["amplitude"] == 0.222 and summary["draws_sized_to_plant"]["ratio"] < 0.1
    res = jaxne.montecarlo.montecarlo(load(GANTRY), 2, 0, chunk=2, t1=0.5, progress=False)
    assert res.record["mc_config"] == summary["mc_config"] and res.record["force_units"] == ["N", "N"]
    assert dataclasses.asdict(sized_config(load(GANTRY)))["amplitude"] == 0.222
