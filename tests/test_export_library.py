"""The shipped FMI export library (fmus/export_library.py): built from the committed source,
undamaged, and what a rebuild from that source gives (issue 11: users need no compiler)."""
import json
import shutil
import subprocess

import pytest

from fmus import export_library as el


def test_the_shipped_library_is_built_from_the_committed_source():
    record = json.loads(el.RECORD.read_text())
    assert record["source_sha256"] == el.sha256(el.SOURCE)
    assert record["library_sha256"] == el.sha256(el.LIBRARY)
    assert el.library_path() == el.LIBRARY


def test_a_changed_source_or_a_damaged_library_is_refused_by_name(tmp_path, monkeypatch):
    for name in ("SOURCE", "LIBRARY", "RECORD"):
        copy = tmp_path / getattr(el, name).name
        shutil.copy(getattr(el, name), copy)
        monkeypatch.setattr(el, name, copy)
    el.SOURCE.write_text(el.SOURCE.read_text() + "\n/* changed */\n")
    with pytest.raises(el.ExportLibraryError, match="built from another vskwalk_fmi2.c"):
        el.library_path()
    el.LIBRARY.write_bytes(el.LIBRARY.read_bytes() + b"\0")
    with pytest.raises(el.ExportLibraryError, match="does not match the hash"):
        el.library_path()


def _fmi_symbols(library) -> set[str]:
    listing = subprocess.run(["nm", "-D", "--defined-only", str(library)], capture_output=True,
                             text=True, check=True).stdout
    return {line.split()[-1] for line in listing.splitlines() if line.split()[-1].startswith("fmi2")}


def test_a_rebuild_from_the_source_exports_the_same_fmi_functions(tmp_path):
    if shutil.which("cc") is None and shutil.which("gcc") is None or shutil.which("nm") is None:
        pytest.skip("no C compiler or nm here")
    rebuilt = tmp_path / el.LIBRARY.name
    el.compile_library(rebuilt)
    shipped = _fmi_symbols(el.LIBRARY)
    assert _fmi_symbols(rebuilt) == shipped
    assert len(shipped) == 34 and "fmi2DoStep" in shipped   # every FMI 2.0 CS function
