"""Run by the tests in fresh processes (device count, jax.distributed and XLA's default
optimisation level need a new JAX)."""

import json
import os
import pathlib
import signal
import sys

import numpy as np

TINY = pathlib.Path(__file__).with_name("data") / "tiny.toml"
#: the sharded test's second run: lossy communication and noisy sensing
REALISM = {"communication.dropout": 0.3, "sensing.noise": [0.02, 0.02, 0.005]}


def main():
    mode, out = sys.argv[1], sys.argv[2]
    import jax

    if mode == "distributed":
        pid, port = int(sys.argv[3]), sys.argv[4]
        jax.distributed.initialize(f"127.0.0.1:{port}", num_processes=2, process_id=pid)
    import jaxne  # noqa: F401
    from jaxne.montecarlo import montecarlo
    from jaxne.scenarios import load

    sc = load(TINY)
    if mode == "sharded":  # 8 samples in one chunk over 4 devices; the parent compares
        assert len(jax.devices()) == 4, jax.devices()
        a = montecarlo(sc, 8, 3, chunk=8, t1=0.3, progress=False)
        np.savez(out, **{f: getattr(a, f) for f in ("error", "effort", "peak_u", "d_hat", "mu_error", "finite")})
        print(json.dumps({"devices": len(jax.devices())}))
    elif mode == "sharded-realism":  # the same beyond the ideal model: dropouts and noise
        assert len(jax.devices()) == 4, jax.devices()
        b = montecarlo(load(TINY, REALISM), 8, 3, chunk=8, t1=0.3, progress=False)
        np.savez(out, **{f: getattr(b, f) for f in ("error", "effort", "peak_u", "d_hat", "mu_error", "finite")})
        print(json.dumps({"devices": len(jax.devices())}))
    elif mode == "distributed":
        res = montecarlo(sc, 4, 5, chunk=1, t1=0.3, out=out, progress=False)
        print(json.dumps({"process": jax.process_index(), "count": jax.process_count(),
                          "aggregated": res is not None}))
    elif mode == "ideal-loop":  # test_realism's bit-for-bit run, at XLA's default optimisation
        sys.path.insert(0, str(pathlib.Path(__file__).parent))
        from test_realism import final_states

        np.savez(out, **final_states(sc))
    elif mode == "die-after-first-chunk":  # SIGKILL itself once its first chunk is on disk
        montecarlo(sc, 6, 7, chunk=2, t1=0.3, out=out, progress=False,
                   on_chunk=lambda k, arrays: os.kill(os.getpid(), signal.SIGKILL))


if __name__ == "__main__":
    main()
