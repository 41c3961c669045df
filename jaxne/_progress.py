"""One progress-bar helper (tqdm) for the Python loops over chunks; a no-op when disabled."""

from __future__ import annotations

__all__ = ["progress_bar"]


class _NoBar:
    def update(self, k=1):
        pass

    def set_postfix(self, **kw):
        pass

    def close(self):
        pass


def progress_bar(total: int, desc: str, unit: str, enabled: bool = True):
    """A ``tqdm`` bar over ``total`` items, or an object with the same methods doing nothing."""
    if not enabled:
        return _NoBar()
    try:
        from tqdm.auto import tqdm
    except ImportError:  # pragma: no cover
        return _NoBar()
    return tqdm(total=total, desc=desc, unit=unit, leave=False)
