"""The FMUs' FMI 2.0 export library (fmus/export/vskwalk_fmi2.c), shipped prebuilt.

Users need no compiler: the library is committed as ``fmus/export/vskwalk_fmi2.abi3.so``
(Linux x86-64, CPython's stable ABI, so one binary serves every CPython from 3.11 on),
with ``vskwalk_fmi2.json`` recording the SHA-256 of the source it was built from, of the
binary itself, the compiler and the flags. Every build of the FMUs checks both hashes, so a
changed source without a rebuilt binary, or a damaged binary, is refused by name. After
changing the source, rebuild with ``python -m fmus.export_library`` (needs a C compiler
and the Python headers) and commit both files.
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
RECORD = EXPORT_DIR / "vskwalk_fmi2.json"
FLAGS = ["-shared", "-fPIC", "-O2", "-std=c11", "-Wall", "-Wextra", "-Werror",
         "-fvisibility=hidden"]


class ExportLibraryError(RuntimeError):
    """The shipped export library is missing, damaged or not built from the current source."""


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def library_path() -> Path:
    """The shipped library, after checking it against its record."""
    if not LIBRARY.is_file() or not RECORD.is_file():
        raise ExportLibraryError(f"the FMI export library {LIBRARY} or its record {RECORD.name} "
                                 f"is missing: rebuild with python -m fmus.export_library")
    record = json.loads(RECORD.read_text())
    if record.get("library_sha256") != sha256(LIBRARY):
        raise ExportLibraryError(f"{LIBRARY.name} does not match the hash in {RECORD.name} "
                                 f"(damaged?): rebuild with python -m fmus.export_library")
    if record.get("source_sha256") != sha256(SOURCE):
        raise ExportLibraryError(f"{LIBRARY.name} was built from another {SOURCE.name}: rebuild "
                                 f"with python -m fmus.export_library")
    return LIBRARY


def compile_library(target: Path, compiler: Optional[str] = None) -> list[str]:
    """Compile the source into ``target``; the command line used."""
    compiler = compiler or os.environ.get("CC") or shutil.which("cc") or "gcc"
    include = sysconfig.get_paths()["include"]
    command = [compiler, *FLAGS, f"-I{include}", str(SOURCE), "-o", str(target)]
    subprocess.run(command, check=True)
    return command


def build(compiler: Optional[str] = None) -> Path:
    """Rebuild the shipped library and its record from the source."""
    with tempfile.TemporaryDirectory() as folder:
        built = Path(folder) / LIBRARY.name
        command = compile_library(built, compiler)
        version = subprocess.run([command[0], "--version"], capture_output=True,
                                 text=True).stdout.splitlines()[0]
        os.replace(built, LIBRARY)
    RECORD.write_text(json.dumps({
        "source_sha256": sha256(SOURCE), "library_sha256": sha256(LIBRARY),
        "compiler": version, "flags": FLAGS,
        "python_headers": sysconfig.get_python_version(), "abi": "abi3 (Py_LIMITED_API 3.11)",
        "platform": sysconfig.get_platform()}, indent=2) + "\n")
    return LIBRARY


def main(argv: Optional[list[str]] = None) -> int:
    parser = argparse.ArgumentParser(description="Rebuild (or --check) the FMI export library.")
    parser.add_argument("--check", action="store_true", help="only check it against its record")
    args = parser.parse_args(argv)
    try:
        print(library_path() if args.check else build())
    except (ExportLibraryError, subprocess.CalledProcessError) as error:
        print(f"export library: {error}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
