"""Where does the paper's algorithm stop converging? usv-monotone beyond the ideal model: the
final relative error (median, 10-90 % band over samples) and the time to 1e-2 against the
dropout probability, the thrust limit, the communication period, the sensing noise and the
control period. Each setting is one batched Monte Carlo call (jaxne.montecarlo.sweep): every
value on the same disturbances, plants, dropout patterns and noise draws.

Run:  python examples/robustness.py                    # the README's study (about 30 min, 2 cores)
      python examples/robustness.py --samples 2 --t1 5 --out /tmp/rob    # a quick look
      python examples/robustness.py --readme             # its table into README.md
"""

import argparse
import json
import pathlib

import jaxne
from jaxne.plots import sweep_figure
from jaxne.sweeps import sweep, sweep_table

ROOT = pathlib.Path(__file__).resolve().parents[1]
#: setting -> (values, axis label); a thrust limit F is [F, F, 5 F]: surge force, sway force (N)
#: and yaw moment (N m); the paper's gains command up to 4.4e3 N, 4.8e3 N and 2.2e4 N m
STUDY = {
    "communication.dropout": ([0.0, 0.3, 0.6, 0.8, 0.9, 0.95], "dropout probability per packet"),
    "actuators.limit": ([[f, f, 5 * f] for f in (3000.0, 1000.0, 300.0, 100.0, 30.0, 10.0)],
                        "surge/sway force limit F (N; yaw moment 5F N m)"),
    "communication.period": ([1e-3, 3e-3, 1e-2, 3e-2, 0.1, 0.3], "communication period (s)"),
    "sensing.noise": ([[s, s, s / 10] for s in (0.0, 0.01, 0.1, 1.0, 3.0, 10.0)],
                      "position noise std (m; heading: /10 rad)"),
    "control.period": ([1e-3, 1.5e-3, 2e-3, 3e-3], "control period (s)"),
}


def main(out=ROOT / "docs" / "robustness", samples=6, t1=300.0):
    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    problem = jaxne.scenarios.load("usv-monotone")
    results = [sweep(problem, key, values, samples, 0, t1=t1) for key, (values, _) in STUDY.items()]
    data = {"scenario": problem.name, "samples": samples, "t1": t1,
            "sweeps": {r.setting: r.rows() for r in results}}
    (out / "robustness.json").write_text(json.dumps(data, indent=1))
    sweep_figure(results, out / "robustness.png", name=f"{problem.name}, {samples} samples, {t1:g} s",
                 labels={k: v[1] for k, v in STUDY.items()})
    return data


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=6)
    ap.add_argument("--t1", type=float, default=300.0)
    ap.add_argument("--out", default=str(ROOT / "docs" / "robustness"))
    ap.add_argument("--readme", action="store_true", help="write the table into README.md")
    a = ap.parse_args()
    if a.readme:
        text = (ROOT / "README.md").read_text()
        head, rest = text.split("<!-- robustness -->", 1)
        _, tail = rest.split("<!-- /robustness -->", 1)
        data = json.loads((pathlib.Path(a.out) / "robustness.json").read_text())
        (ROOT / "README.md").write_text(f"{head}<!-- robustness -->\n\n{sweep_table(data)}\n\n"
                                        f"<!-- /robustness -->{tail}")
    else:
        print(sweep_table(main(a.out, a.samples, a.t1)))
