"""Run by test_montecarlo.py in fresh processes (device count and jax.distributed need a new JAX)."""

import json
import sys

import numpy as np


def main():
    mode, out = sys.argv[1], sys.argv[2]
    import jax

    if mode == "distributed":
        pid, port = int(sys.argv[3]), sys.argv[4]
        jax.distributed.initialize(f"127.0.0.1:{port}", num_processes=2, process_id=pid)
    import jaxne  # noqa: F401
    from jaxne.montecarlo import montecarlo
    from jaxne.scenarios import load

    sc = load("usv-monotone")
    if mode == "sharded":
        assert len(jax.devices()) == 4, jax.devices()
        a = montecarlo(sc, 8, 3, chunk=8, t1=0.5, progress=False)
        b = montecarlo(sc, 8, 3, chunk=8, t1=0.5, progress=False, devices=jax.devices()[:1])
        diff = max(float(np.nanmax(np.abs(getattr(a, f).astype(float) - getattr(b, f).astype(float))))
                   for f in ("error", "effort", "peak_u", "d_hat", "mu_error", "finite"))
        print(json.dumps({"devices": len(jax.devices()), "diff": diff}))
    elif mode == "distributed":
        res = montecarlo(sc, 4, 5, chunk=2, t1=0.5, out=out, progress=False)
        mine = sorted(p.name for p in __import__("pathlib").Path(out, "chunks").glob("chunk_*.npz"))
        print(json.dumps({"process": jax.process_index(), "count": jax.process_count(),
                          "aggregated": res is not None, "files": mine}))
    elif mode == "slow-chunks":
        montecarlo(sc, 6, 7, chunk=2, t1=0.5, out=out, progress=False, resume=True)


if __name__ == "__main__":
    main()
