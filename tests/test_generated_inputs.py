"""Generated system files and parameter sets (hypothesis): each ends in a clear refusal
(ParameterError naming what is wrong) or a valid run, never another exception or garbage."""
import copy
import json
import math
import re

import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from orchestration.cli import SYSTEMS_DIR  # noqa: E402
from orchestration.local import COMPONENTS  # noqa: E402
from orchestration.master import run  # noqa: E402
from orchestration.system import system_from_dict  # noqa: E402
from plant.component import PARAMETER, ComponentError, ParameterError  # noqa: E402

PASSIVE = json.loads((SYSTEMS_DIR / "sslip_passive.json").read_text())
SETTINGS = settings(max_examples=40, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow])

json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-5, 5)
    | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=6), inner,
                                                                 max_size=3),
    max_leaves=6)


def _paths(data, prefix=()):
    """Every place in a JSON document (as key paths)."""
    yield prefix
    if isinstance(data, dict):
        for key, value in data.items():
            yield from _paths(value, (*prefix, key))
    elif isinstance(data, list):
        for k, value in enumerate(data):
            yield from _paths(value, (*prefix, k))


PLACES = [p for p in _paths(PASSIVE) if p]


def _replaced(data, path, value):
    data = copy.deepcopy(data)
    target = data
    for key in path[:-1]:
        target = target[key]
    target[path[-1]] = value
    return data


def _finite_or_stopped(result) -> bool:
    """A run's recorded reals are finite wherever it did not report a stop."""
    data = result.data
    return all(math.isfinite(v) for name in data.dtype.names if data.dtype[name].kind == "f"
               and name != "plant.event_time" for v in data[name][:-1])


@SETTINGS
@given(st.sampled_from(PLACES), json_values)
def test_a_system_file_with_one_field_replaced_is_refused_clearly_or_runs(place, value):
    data = _replaced(PASSIVE, place, value)
    try:
        system = system_from_dict(data, source="generated")
        result = run(system, stop_time=0.02, backend="local")
    except ParameterError as refused:
        assert str(refused)
        return
    assert result.stop_reason in ("stop_time", "terminated", "error")
    if result.stop_reason != "stop_time":
        assert result.failure_message or result.failure_log
    assert _finite_or_stopped(result)


numbers = st.floats(allow_nan=True, allow_infinity=True) | st.integers(-3, 3)


@pytest.mark.parametrize("model", sorted(COMPONENTS))
def test_generated_parameter_sets_are_refused_naming_a_parameter_or_give_finite_outputs(model):
    cls = COMPONENTS[model]
    names = [v.name for v in cls.variables if v.causality == PARAMETER and v.type != "String"]

    @SETTINGS
    @given(st.dictionaries(st.sampled_from(names), numbers, min_size=1, max_size=3))
    def check(parameters):
        component = cls()
        try:
            for name, value in parameters.items():
                variable = cls.variables[cls.index[name]]
                component.set((cls.index[name],), (value,), variable.type)
            component.setup(0.0)
            component.initialize()
        except (ComponentError, ValueError, ArithmeticError) as refused:
            named = re.findall(r"[A-Za-z_][A-Za-z0-9_]*", str(refused))
            assert any(word in cls.index for word in named), refused
            return
        for k in range(3):
            try:
                running = component.do_step(k * 1e-3, 1e-3)
            except ComponentError as failed:   # the model cannot go on, and says why
                assert str(failed)
                return
            if not running:
                assert component.stop_message
                return
        outputs = [i for i, v in enumerate(cls.variables) if v.causality == "output"
                   and v.type == "Real" and v.name != "event_time"]
        assert all(math.isfinite(x) for x in component.get(outputs))

    check()
