"""Optional numba compilation of the plant's numeric kernels.

The kernels are written in plain numba-compatible Python on floats. In the project they are
compiled with numba; inside an FMU the build rewrites the USE_NUMBA line so that the same
code runs as plain Python unless the host process sets VSKWALK_FMU_NUMBA=1 (numba, like
numpy, then comes from the host). VSKWALK_NO_NUMBA=1 turns numba off everywhere.

numba caches compiled kernels beside their source. Inside an FMU that is the host's
extraction folder, which hosts such as fmpy create afresh for every run, so the cache would
never be used again: there the kernels are cached under ``<cache_root>/numba/<digest of the
FMU's sources>`` instead (:func:`_cache_fmu_kernels`), shared by every extraction and host
process. A folder that cannot be written means numba's own places apply, never a failure.
"""
import os
from pathlib import Path

USE_NUMBA = True
# set by fmus/build.py inside an FMU: the digest of the FMU's vendored sources
FMU_SOURCES_DIGEST = ""


def _identity(*args, **kwargs):
    if len(args) == 1 and callable(args[0]) and not kwargs:
        return args[0]
    return lambda f: f


njit = _identity
if USE_NUMBA and os.environ.get("VSKWALK_NO_NUMBA", "") in ("", "0"):
    try:
        from numba import njit  # noqa: F811
    except ImportError:  # pragma: no cover - numba is a declared dependency
        pass

COMPILED = njit is not _identity


def _cache_fmu_kernels(digest: str) -> None:
    """Put numba's cache of the kernels of this vendored package under the project's cache
    folder (see the module docstring). Uses numba's cache locator list; without it (another
    numba), kernels are cached beside the sources as usual."""
    from numba.core import caching
    from .cache import cache_root
    package = Path(__file__).resolve().parent.parent
    root = cache_root() / "numba" / digest

    class FmuKernelCache(caching._SourceFileBackedLocatorMixin, caching._CacheLocator):
        def __init__(self, py_func, py_file):
            self._py_file = py_file
            self._lineno = py_func.__code__.co_firstlineno
            self._cache_path = str(root / Path(py_file).resolve().parent.relative_to(package))

        def get_cache_path(self):
            return self._cache_path

        @classmethod
        def from_function(cls, py_func, py_file):
            if not Path(py_file).resolve().is_relative_to(package):
                return None
            return super().from_function(py_func, py_file)   # None if it cannot be written

    implementation = getattr(caching, "CacheImpl", None) or getattr(caching, "_CacheImpl", None)
    locators = getattr(implementation, "_locator_classes", None)
    if isinstance(locators, list):
        locators.insert(0, FmuKernelCache)


if COMPILED and FMU_SOURCES_DIGEST:
    _cache_fmu_kernels(FMU_SOURCES_DIGEST)
