"""jaxne's benchmarks (``python -m benchmarks``); the numpy + scipy baseline is ``benchmarks.baseline``."""
