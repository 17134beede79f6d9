"""The FMUs' FMI 2.0 export library and its loader (fmus/export/), shipped prebuilt.

Two binaries go into every FMU: the export library ``vskwalk_fmi2.c`` (binaries/linux64/
vskwalk_fmi2.so: the FMI functions over the Python slave) and the loader
``vskwalk_fmi2_loader.c`` (binaries/linux64/<model>.so: what hosts load; it brings
libpython into a C host and forwards every call). Users need no compiler: both are
committed (``vskwalk_fmi2.abi3.so``, ``vskwalk_fmi2_loader.so``; Linux x86-64, the export
library on CPython's stable ABI, so one binary serves every CPython from 3.11 on), with
``vskwalk_fmi2.json`` recording the SHA-256 of each source and binary, the compiler and the
flags. Every build of the FMUs checks them, so a changed source without a rebuilt binary, or
a damaged binary, is refused by name. After changing a source, rebuild with
``python -m fmus.export_library`` (needs a C compiler and the Python headers) and commit.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
from pathlib import Path
from typing import Optional

EXPORT_DIR = Path(__file__).resolve().parent / "export"
SOURCE = EXPORT_DIR / "vskwalk_fmi2.c"
LIBRARY = EXPORT_DIR / "vskwalk_fmi2.abi3.so"
LOADER_SOURCE = EXPORT_DIR / "vskwalk_fmi2_loader.c"
LOADER = EXPORT_DIR / "vskwalk_fmi2_loader.so"
RECORD = EXPORT_DIR / "vskwalk_fmi2.json"
#: the export library's name inside an FMU, where the loader looks for it
LIBRARY_IN_FMU = "vskwalk_fmi2.so"
FLAGS = ["-shared", "-fPIC", "-O2", "-std=c11", "-Wall", "-Wextra", "-Werror",
         "-fvisibility=hidden"]
LIBRARY_FLAGS = ["-Wl,-Bsymbolic"]   # its own calls stay inside it (the loader has the names)
LOADER_FLAGS = ["-ldl"]
# (source, binary, extra flags, needs the Python headers)
BINARIES = ((SOURCE, LIBRARY, LIBRARY_FLAGS, True), (LOADER_SOURCE, LOADER, LOADER_FLAGS, False))


class ExportLibraryError(RuntimeError):
    """The shipped export library is missing, damaged or not built from the current source."""


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def source_sha256(source: Path) -> str:
    """SHA-256 of a C source with the headers beside it, which both sources include."""
    digest = hashlib.sha256(source.read_bytes())
    for header in sorted(EXPORT_DIR.glob("*.h")):
        digest.update(header.name.encode() + b"\0" + header.read_bytes())
    return digest.hexdigest()


def _checked(source: Path, binary: Path, record: dict) -> Path:
    if not binary.is_file():
        raise ExportLibraryError(f"{binary} is missing: rebuild with python -m fmus.export_library")
    entry = record.get(binary.name, {})
    if entry.get("library_sha256") != sha256(binary):
        raise ExportLibraryError(f"{binary.name} does not match the hash in {RECORD.name} "
                                 f"(damaged?): rebuild with python -m fmus.export_library")
    if entry.get("source_sha256") != source_sha256(source):
        raise ExportLibraryError(f"{binary.name} was built from another {source.name}: rebuild "
                                 f"with python -m fmus.export_library")
    return binary


def _record() -> dict:
    if not RECORD.is_file():
        raise ExportLibraryError(f"the record {RECORD} is missing: rebuild with "
                                 f"python -m fmus.export_library")
    return json.loads(RECORD.read_text())


def library_path() -> Path:
    """The shipped export library, after checking it against its record."""
    return _checked(SOURCE, LIBRARY, _record())


def loader_path() -> Path:
    """The shipped loader, after checking it against its record."""
    return _checked(LOADER_SOURCE, LOADER, _record())


def compile_binary(source: Path, target: Path, flags: list[str], python: bool,
                   compiler: Optional[str] = None) -> list[str]:
    """Compile ``source`` into ``target``; the command line used."""
    compiler = compiler or os.environ.get("CC") or shutil.which("cc") or "gcc"
    include = [f"-I{sysconfig.get_paths()['include']}"] if python else []
    command = [compiler, *FLAGS, *include, str(source), "-o", str(target), *flags]
    subprocess.run(command, check=True)
    return command


def build(compiler: Optional[str] = None) -> Path:
    """Rebuild both shipped binaries and their record from the sources."""
    record = {}
    with tempfile.TemporaryDirectory() as folder:
        for source, binary, flags, python in BINARIES:
            built = Path(folder) / binary.name
            command = compile_binary(source, built, flags, python, compiler)
            os.replace(built, binary)
            record[binary.name] = {"source_sha256": source_sha256(source),
                                   "library_sha256": sha256(binary), "flags": FLAGS + flags}
    version = subprocess.run([command[0], "--version"], capture_output=True,
                             text=True).stdout.splitlines()[0]
    RECORD.write_text(json.dumps({
        **record, "compiler": version, "python_headers": sysconfig.get_python_version(),
        "abi": "abi3 (Py_LIMITED_API 3.11)", "platform": sysconfig.get_platform()},
        indent=2) + "\n")
    return LIBRARY


def main(argv: Optional[list[str]] = None) -> int:
    parser = argparse.ArgumentParser(description="Rebuild (or --check) the FMI export library.")
    parser.add_argument("--check", action="store_true", help="only check it against its record")
    args = parser.parse_args(argv)
    try:
        print(*(library_path(), loader_path()) if args.check else (build(), LOADER))
    except (ExportLibraryError, subprocess.CalledProcessError) as error:
        print(f"export library: {error}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
