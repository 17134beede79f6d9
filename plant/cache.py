"""Where vskwalk keeps what it builds and compiles: ``$VSKWALK_CACHE``, else
``~/.cache/vskwalk`` (built FMUs under ``built/``, FMU kernels compiled by numba under
``numba/``). Vendored into every FMU, so that the kernels compiled inside one are found
again by the next host process."""
import os
from pathlib import Path


def cache_root() -> Path:
    """$VSKWALK_CACHE, else ~/.cache/vskwalk."""
    return Path(os.environ.get("VSKWALK_CACHE") or Path.home() / ".cache" / "vskwalk")
