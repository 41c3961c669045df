"""jaxne's benchmarks and its independent numpy/scipy baseline (``benchmarks.scipy_baseline``)."""
