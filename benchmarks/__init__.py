"""jaxne's benchmarks (``python -m benchmarks``); the numpy + scipy baseline lives in ``jaxne.baseline``."""
