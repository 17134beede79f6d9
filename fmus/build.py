"""Build the project's FMUs with pythonfmu, each with its own vendored copy of the code.

Every pythonfmu instance puts its FMU's ``resources`` folder first on ``sys.path``, and all
instances share one interpreter. If two FMUs shipped a package called ``plant``, the second
would silently run the first one's copy. So each FMU vendors the project code it needs
under a package name unique to it (``KneeActuator`` → ``kneeactuator_vsk``)::

    resources/knee_actuator.py            the slave script, imports rewritten
    resources/kneeactuator_vsk/base.py    fmus/base.py
    resources/kneeactuator_vsk/plant/...  plant/, _jit.py: numba only with VSKWALK_FMU_NUMBA=1
    resources/pythonfmu/...               added by pythonfmu
    binaries/linux64/KneeActuator.so      the loader of the project's export library
    binaries/linux64/vskwalk_fmi2.so      the export library (fmus/export/)
    resources/vskwalk_python.txt          the libpython, home and site-packages a C host loads

Imports are rewritten textually: ``from plant.x import``, ``import plant.x as y`` and
``from fmus.base import`` become imports from the unique package. Only numpy and scipy
come from the host. The FMU archive is rewritten with sorted entries and fixed
timestamps, so building the same sources twice gives byte-identical files.

To add an FMU, add one line to :data:`FMU_SCRIPTS`.
"""
from __future__ import annotations

import argparse
import contextlib
import fcntl
import hashlib
import os
import re
import shutil
import site
import sys
import sysconfig
import tempfile
import zipfile
from pathlib import Path
from typing import Iterable, Optional

import pythonfmu
from pythonfmu.builder import FmuBuilder

from plant.cache import cache_root

from .export_library import LIBRARY_IN_FMU, library_path, loader_path

FMUS_DIR = Path(__file__).resolve().parent
PROJECT_ROOT = FMUS_DIR.parent

# FMU name (= slave class name = modelIdentifier) -> (slave script in fmus/, packages it needs)
FMU_SCRIPTS: dict[str, tuple[str, list[str]]] = {
    "KneeActuator": ("knee_actuator.py", ["plant"]),
    "SslipPlant": ("sslip_plant.py", ["plant"]),
    "StiffnessController": ("stiffness_controller.py", ["controller", "plant"]),
    "BipedPlant": ("biped_plant.py", ["plant"]),
    "BipedController": ("biped_controller.py", ["controller", "plant"]),
}

VENDORABLE_PACKAGES = ("plant", "controller")
ALWAYS_VENDORED = ("plant",)   # fmus/base.py runs plant.component


def _store_default_references(vendored: Path):
    """StiffnessController: ship the default gaits' fitted references, so that its
    initialisation loads them instead of searching and fitting in plain Python (seconds)."""
    from controller.references import FAST_GAIT, SLOW_GAIT, write_store
    from plant.params import SslipParams
    params = SslipParams.from_normalised(SLOW_GAIT.zeta_n, SLOW_GAIT.beta0)
    write_store(vendored / "controller" / "references.json",
                [(SLOW_GAIT, params), (FAST_GAIT, params)])


# FMU name -> function(vendored package dir) that adds generated resources
FMU_RESOURCES = {"StiffnessController": _store_default_references}
_ZIP_EPOCH = (1980, 1, 1, 0, 0, 0)


class BuildError(RuntimeError):
    """The sources cannot be vendored or the built FMU is not what was asked for."""


def build_fmus(dest: str | Path = "build/fmus", names: Optional[Iterable[str]] = None) -> list[Path]:
    """Build the FMUs named in ``names`` (default: all of :data:`FMU_SCRIPTS`) into ``dest``."""
    names = list(FMU_SCRIPTS) if names is None else list(names)
    unknown = sorted(set(names) - set(FMU_SCRIPTS))
    if unknown:
        raise BuildError(f"unknown FMU(s) {unknown}; known: {sorted(FMU_SCRIPTS)}")
    paths = []
    for name in names:
        script, packages = FMU_SCRIPTS[name]
        paths.append(build_fmu(name, FMUS_DIR / script, packages, dest))
    return paths


def build_fmu(name: str, script: str | Path, packages: Iterable[str], dest: str | Path) -> Path:
    """Build one FMU ``dest/<name>.fmu`` from ``script``, vendoring ``packages`` of the project."""
    dest = Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    # built beside its destination and renamed into place: a reader (or a second build)
    # never sees half an FMU
    with tempfile.TemporaryDirectory(prefix=f"vskwalk_{name}_") as staging, \
            tempfile.TemporaryDirectory(prefix=f".{name}-", dir=dest) as built:
        staged_script, vendored = stage_sources(name, Path(script), packages, Path(staging))
        if name in FMU_RESOURCES:
            FMU_RESOURCES[name](vendored)
        with _isolated_imports(staged_script.stem, vendored.name):
            fmu = Path(FmuBuilder.build_FMU(staged_script, built, project_files=[vendored]))
        if fmu.name != f"{name}.fmu":
            raise BuildError(f"{script} defines model {fmu.stem!r}, expected class {name!r}")
        finish_archive(fmu, name)
        target = dest / fmu.name
        os.replace(fmu, target)
        return target


# --- the content-addressed cache of built FMUs ----------------------------------------------
def sources_digest() -> str:
    """A hash of everything a built FMU is made of: the FMU scripts, the vendorable
    packages, the build itself, the export library and the pythonfmu version."""
    digest = hashlib.sha256(f"pythonfmu {pythonfmu.__version__}\n".encode())
    for part in (library_path().read_bytes(), loader_path().read_bytes(),
                 python_for_c_hosts().encode()):
        digest.update(part)
    files = sorted(FMUS_DIR.glob("*.py"))
    for package in VENDORABLE_PACKAGES:
        files += sorted((PROJECT_ROOT / package).rglob("*.py"))
    for path in files:
        digest.update(str(path.relative_to(PROJECT_ROOT)).encode() + b"\0")
        digest.update(path.read_bytes() + b"\0")
    return digest.hexdigest()[:20]


def cached_fmus(names: Optional[Iterable[str]] = None) -> Path:
    """The folder of built FMUs for the current sources (default: all of :data:`FMU_SCRIPTS`),
    building only those missing: ``<cache_root>/built/<sources digest>/<name>.fmu``. Builds
    go to a temporary file renamed into place under a lock, so concurrent runs share one
    build and never see a partial FMU."""
    names = list(FMU_SCRIPTS) if names is None else list(names)
    folder = cache_root() / "built" / sources_digest()
    missing = [n for n in names if not (folder / f"{n}.fmu").is_file()]
    if not missing:
        return folder
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / ".lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        for name in [n for n in missing if not (folder / f"{n}.fmu").is_file()]:
            with tempfile.TemporaryDirectory(prefix=f".{name}-", dir=folder) as staging:
                built = build_fmus(staging, [name])[0]
                os.replace(built, folder / built.name)
    return folder


def vendored_package_name(fmu_name: str) -> str:
    """The package name under which ``fmu_name`` ships the project code."""
    return f"{fmu_name.lower()}_vsk"


def stage_sources(name: str, script: Path, packages: Iterable[str], staging: Path) -> tuple[Path, Path]:
    """Copy the script and the vendored package into ``staging``; return both paths."""
    package = vendored_package_name(name)
    vendored = staging / package
    vendored.mkdir()
    (vendored / "__init__.py").write_text(f'"""vskwalk code vendored into the {name} FMU."""\n')
    shutil.copy2(FMUS_DIR / "base.py", vendored / "base.py")
    for source_package in dict.fromkeys([*ALWAYS_VENDORED, *packages]):
        if source_package not in VENDORABLE_PACKAGES:
            raise BuildError(f"cannot vendor {source_package!r}; only {VENDORABLE_PACKAGES}")
        shutil.copytree(PROJECT_ROOT / source_package, vendored / source_package,
                        ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    staged_script = staging / script.name
    shutil.copy2(script, staged_script)
    for source in sorted([staged_script, *vendored.rglob("*.py")]):
        source.write_text(rewrite_imports(source.read_text(), package, source))
    _numba_opt_in(vendored)
    return staged_script, vendored


_IMPORT_RE = re.compile(
    r"^(?P<indent>[ \t]*)(?P<keyword>from|import)[ \t]+(?P<top>plant|controller|fmus)"
    r"(?P<rest>\b.*)$", re.MULTILINE)


def rewrite_imports(source: str, package: str, path: Path | str = "<source>") -> str:
    """Point absolute imports of plant/controller/fmus at the vendored ``package``.

    ``fmus`` maps to the package itself (it holds ``base.py``). A bare ``import plant.x``
    cannot be rewritten without changing the names it binds, so it is refused.
    """
    def replace(match: re.Match) -> str:
        top = match["top"]
        target = package if top == "fmus" else f"{package}.{top}"
        rest = match["rest"]
        if match["keyword"] == "import" and " as " not in rest:
            raise BuildError(f"{path}: write 'from {top}... import ...' or "
                             f"'import {top}... as ...' instead of {match[0].strip()!r}")
        return f"{match['indent']}{match['keyword']} {target}{rest}"

    return _IMPORT_RE.sub(replace, source)


NUMBA_OPT_IN = 'USE_NUMBA = os.environ.get("VSKWALK_FMU_NUMBA", "") == "1"'


def _numba_opt_in(vendored: Path):
    """Inside an FMU the kernels run as plain Python unless the host process sets
    VSKWALK_FMU_NUMBA=1 (numba is never shipped: it then comes from the host, like numpy);
    compiled, they are cached under the digest of the vendored sources (plant/_jit.py)."""
    digest = hashlib.sha256()
    for source in sorted(vendored.rglob("*.py")):
        digest.update(str(source.relative_to(vendored)).encode() + b"\0" + source.read_bytes())
    for jit in sorted(vendored.rglob("_jit.py")):
        text = jit.read_text()
        for line, replacement in (("USE_NUMBA = True", NUMBA_OPT_IN),
                                  ('FMU_SOURCES_DIGEST = ""',
                                   f'FMU_SOURCES_DIGEST = "{digest.hexdigest()[:20]}"')):
            text, count = re.subn(f"^{re.escape(line)}$", replacement, text, flags=re.MULTILINE)
            if count != 1:
                raise BuildError(f"{jit}: expected one line {line!r}")
        jit.write_text(text)


@contextlib.contextmanager
def _isolated_imports(script_module: str, package: str):
    """Undo what pythonfmu's builder leaves in this process: the staged modules it
    imported and the staging folder on sys.path (else a later FMU instance in this process
    would run the staged copy instead of its own resources)."""
    saved_path = list(sys.path)
    try:
        yield
    finally:
        sys.path[:] = saved_path
        for module in [m for m in sys.modules
                       if m == script_module or m == package or m.startswith(package + ".")]:
            del sys.modules[module]


def python_for_c_hosts() -> str:
    """``resources/vskwalk_python.txt``, read by the loader in a C host: the shared libpython
    of this Python (empty if it has none), its home (``sys.base_prefix``, for PYTHONHOME),
    then its site-packages folders, one per line."""
    libdir, soname = sysconfig.get_config_var("LIBDIR"), sysconfig.get_config_var("INSTSONAME")
    libpython = os.path.join(libdir, soname) if libdir and soname and ".so" in soname else ""
    return "\n".join([libpython if os.path.isfile(libpython) else "", sys.base_prefix,
                      *site.getsitepackages()]) + "\n"


def finish_archive(archive: Path, name: str):
    """Rewrite ``archive`` with the project's binaries in place of pythonfmu's: the loader as
    binaries/linux64/<name>.so, the export library beside it, the Python to load in a C
    host in resources/vskwalk_python.txt (fmus/export_library.py); sorted entries, fixed
    timestamps and permissions."""
    with zipfile.ZipFile(archive) as source:
        entries = [(info.filename, source.read(info)) for info in source.infolist()
                   if not info.filename.startswith("binaries/")]
    entries += [(f"binaries/linux64/{name}.so", loader_path().read_bytes()),
                (f"binaries/linux64/{LIBRARY_IN_FMU}", library_path().read_bytes()),
                ("resources/vskwalk_python.txt", python_for_c_hosts().encode())]
    with zipfile.ZipFile(archive, "w", zipfile.ZIP_DEFLATED) as target:
        for filename, data in sorted(entries):
            info = zipfile.ZipInfo(filename, date_time=_ZIP_EPOCH)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            target.writestr(info, data)


def main(argv: Optional[list[str]] = None) -> int:
    """``python -m fmus.build [--dest DIR] [NAME ...]``."""
    parser = argparse.ArgumentParser(description="Build the vskwalk FMUs.")
    parser.add_argument("--dest", default="build/fmus", help="output folder (build/fmus)")
    parser.add_argument("names", nargs="*", help=f"FMUs to build (default all: {list(FMU_SCRIPTS)})")
    args = parser.parse_args(argv)
    for path in build_fmus(args.dest, args.names or None):
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
