"""The installed package's version, read from its metadata (``pyproject.toml`` is the one place
it is written)."""

import importlib.metadata

try:
    __version__ = importlib.metadata.version("jaxne")
except importlib.metadata.PackageNotFoundError:  # a source tree that was never installed
    __version__ = "0+unknown"
