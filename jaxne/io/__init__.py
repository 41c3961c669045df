"""Files that outlast the process: atomic writes (a reader never sees half a file), the folder
lock of a run, and the provenance block every result file carries. The verbs write through it;
public: :func:`atomic_write_json` and :func:`provenance`, for a user's own result files."""

from ._files import atomic_write_json as atomic_write_json
from ._provenance import provenance as provenance

__all__ = ["atomic_write_json", "provenance"]
