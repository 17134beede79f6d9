"""Output folders: checked before a run, one writer at a time, atomic files, strict JSON."""
import json
import math
import multiprocessing
import os

import numpy as np
import pytest

from orchestration.outputs import (LOCK_NAME, OutputError, atomic_file, check_output_dir,
                                   check_output_file, json_text, output_lock, write_json)


def test_an_existing_file_is_not_an_output_folder(tmp_path):
    (tmp_path / "taken").write_text("x")
    with pytest.raises(OutputError, match="--output .*taken: exists and is not a folder"):
        check_output_dir("--output", tmp_path / "taken")
    with pytest.raises(OutputError, match="is a file, not a folder"):
        check_output_dir("--output", tmp_path / "taken" / "below")


def test_a_creatable_folder_is_accepted_and_not_created(tmp_path):
    target = tmp_path / "a" / "b"
    assert check_output_dir("--output", target) == target
    assert not (tmp_path / "a").exists()


def test_an_unwritable_parent_is_refused(tmp_path):
    if os.geteuid() == 0:
        pytest.skip("root may write anywhere")
    locked = tmp_path / "ro"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        with pytest.raises(OutputError, match="not writable"):
            check_output_dir("--output", locked / "out")
    finally:
        locked.chmod(0o700)


def test_an_output_file_must_not_be_a_folder(tmp_path):
    with pytest.raises(OutputError, match="is a folder, not a file"):
        check_output_file("--output", tmp_path)
    assert check_output_file("--output", tmp_path / "x.ssp") == tmp_path / "x.ssp"


def _hold_lock(folder, ready, release):
    with output_lock("--output", folder):
        ready.set()
        release.wait(30)


def test_a_second_writer_of_one_folder_is_refused_while_the_first_holds_it(tmp_path):
    context = multiprocessing.get_context("spawn")
    ready, release = context.Event(), context.Event()
    holder = context.Process(target=_hold_lock, args=(tmp_path / "out", ready, release))
    holder.start()
    try:
        assert ready.wait(60)
        with pytest.raises(OutputError, match=rf"another run \(pid {holder.pid}\) is writing"):
            with output_lock("--output", tmp_path / "out"):
                pass
    finally:
        release.set()
        holder.join(30)
    with output_lock("--output", tmp_path / "out"):   # free again once the first is done
        assert (tmp_path / "out" / LOCK_NAME).exists()


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    target = tmp_path / "results.csv"
    target.write_text("old\n")
    with pytest.raises(RuntimeError):
        with atomic_file(target) as stream:
            stream.write("half a fi")
            raise RuntimeError("interrupted")
    assert target.read_text() == "old\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results.csv"]


def test_json_is_strict_non_finite_numbers_become_null(tmp_path):
    value = {"a": math.nan, "b": [1.0, math.inf, -math.inf], "c": np.float64("nan"),
             "d": np.array([1.5, np.nan]), "e": np.int32(3), "f": "text"}
    text = json_text(value)
    assert "NaN" not in text and "Infinity" not in text
    assert json.loads(text) == {"a": None, "b": [1.0, None, None], "c": None,
                                "d": [1.5, None], "e": 3, "f": "text"}
    write_json(tmp_path / "s.json", value)
    assert json.loads((tmp_path / "s.json").read_text(), parse_constant=pytest.fail)["a"] is None
