"""Module-level sweep tasks for tests/test_sweep.py (workers import them by name)."""
import os
import time
from pathlib import Path


def square(case: dict, shared: dict, timeout: float) -> dict:
    """x² of the case; each call leaves a marker file in ``shared["marks"]`` (if given)."""
    marks = shared.get("marks") if shared else None
    if marks:
        Path(marks, f"{case['x']!r}-{os.getpid()}-{time.monotonic_ns()}").touch()
    if case["x"] == 13:
        raise ValueError("13 is refused")
    if case["x"] == 99:
        time.sleep(60.0)          # a case that hangs
    if case["x"] == 77:
        os._exit(1)               # a case whose worker dies
    time.sleep(shared.get("pause", 0.0) if shared else 0.0)
    return {"outcome": "ok", "value": case["x"] ** 2}
