"""Where does the paper's algorithm stop converging? usv-monotone beyond the ideal model: the
final relative error (median, 10-90 % band over samples) and the time to 1e-2 against the
dropout probability, the thrust limit, the communication period, the sensing noise and the
control period. Each setting is one batched Monte Carlo call (jaxne.montecarlo.sweep): every
value on the same disturbances, plants, dropout patterns and noise draws.

Run:  python examples/robustness.py                    # the README's study (about 30 min, 2 cores)
      python examples/robustness.py --samples 2 --t1 5 --out /tmp/rob    # a quick look
      python examples/robustness.py --only sensing.noise # rerun one sweep, keep the others
      python examples/robustness.py --readme             # its table into README.md
"""

import argparse
import json
import pathlib

import jaxne
from jaxne.figures import sweep_figure
from jaxne.sweeps import sweep, sweep_table

ROOT = pathlib.Path(__file__).resolve().parents[1]
#: setting (and a note) -> (values, axis label, base overrides); a thrust limit F is [F, F, 5 F]: surge and
#: sway force (N), yaw moment (N m); the paper's gains command up to 4.4e3 N, 4.8e3 N, 2.2e4 N m
STUDY = {
    "communication.dropout": ([0.0, 0.3, 0.6, 0.8, 0.9, 0.95], "dropout probability per packet", {}),
    "actuators.limit": ([[f, f, 5 * f] for f in (3000.0, 1000.0, 300.0, 100.0, 30.0, 10.0)],
                        "surge/sway force limit F (N; yaw moment 5F N m)", {}),
    "actuators.limit (anti-windup)": ([[f, f, 5 * f] for f in (3000.0, 1000.0, 300.0, 100.0, 30.0, 10.0)],
                                      "force limit F with anti-windup (N)",
                                      {"actuators.limit": 1.0, "actuators.anti_windup": True}),
    "communication.period": ([1e-3, 3e-3, 1e-2, 3e-2, 0.1, 0.3], "communication period (s)", {}),
    "sensing.noise": ([[s, s, s / 10] for s in (1e-3, 1e-2, 0.1, 0.3, 1.0, 3.0)],
                      "position noise std (m; heading: /10 rad)", {}),
    # at dt = 2.5e-4 so that the held command, not the integrator, is what is measured
    "control.period": ([2.5e-4, 5e-4, 1e-3], "control period (s; dt = 2.5e-4)",
                       {"simulation.dt": 2.5e-4}),
}


def main(out=ROOT / "docs" / "robustness", samples=6, t1=300.0, only=None):
    """Run the sweeps (``only``: these settings, the others kept from robustness.json)."""
    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "robustness.json"
    data = {"scenario": "usv-monotone", "samples": samples, "t1": t1, "sweeps": {}}
    if only and path.exists():
        data = json.loads(path.read_text())
        assert (data["samples"], data["t1"]) == (samples, t1), "rerun every sweep"
    for key, (values, _, base) in STUDY.items():
        if not only or key in only:
            problem = jaxne.scenarios.load("usv-monotone", base)
            setting = key.split(" (")[0]
            data["sweeps"][key] = sweep(problem, setting, values, samples, 0, t1=t1).rows()
    data["sweeps"] = {k: data["sweeps"][k] for k in STUDY}
    path.write_text(json.dumps(data, indent=1))
    sweep_figure(data["sweeps"], out / "robustness.png", labels={k: v[1] for k, v in STUDY.items()},
                 name=f"usv-monotone, {samples} samples, {t1:g} s")
    return data


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=6)
    ap.add_argument("--t1", type=float, default=300.0)
    ap.add_argument("--out", default=str(ROOT / "docs" / "robustness"))
    ap.add_argument("--readme", action="store_true", help="write the table into README.md")
    ap.add_argument("--only", default=None, help="comma-separated settings to rerun")
    a = ap.parse_args()
    if a.readme:
        text = (ROOT / "README.md").read_text()
        head, rest = text.split("<!-- robustness -->", 1)
        _, tail = rest.split("<!-- /robustness -->", 1)
        data = json.loads((pathlib.Path(a.out) / "robustness.json").read_text())
        (ROOT / "README.md").write_text(f"{head}<!-- robustness -->\n\n{sweep_table(data)}\n\n"
                                        f"<!-- /robustness -->{tail}")
    else:
        print(sweep_table(main(a.out, a.samples, a.t1, a.only and a.only.split(","))))
