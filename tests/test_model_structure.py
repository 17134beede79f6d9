"""The declared direct feedthrough (ModelStructure ``dependencies``) is exact: perturbing an
input moves exactly the outputs declared to depend on it, at states along a run."""
import math

import pytest

from orchestration.local import COMPONENTS
from plant.component import BOOLEAN, INPUT, INTEGER, OUTPUT

STEPS_BETWEEN_STATES = (0, 150, 300, 300)   # 1 ms steps before each sampled state


def _states(cls):
    """Fresh components advanced to a few states of a run from the defaults."""
    component = cls()
    component.setup(0.0)
    component.initialize()
    t = 0.0
    for steps in STEPS_BETWEEN_STATES:
        for _ in range(steps):
            if not component.do_step(t, 1e-3):
                return
            t += 1e-3
        yield component.get_state()


def _moved_outputs(cls, state, index, variable) -> set[str]:
    outputs = [(j, v) for j, v in enumerate(cls.variables) if v.causality == OUTPUT]
    component = cls()
    component.setup(0.0)
    component.initialize()
    component.set_state(state)
    before = [component.get([j], v.type)[0] for j, v in outputs]
    value = component.values[index]
    perturbed = (value + 1 if variable.type == INTEGER else not value
                 if variable.type == BOOLEAN else value * (1 + 1e-3) + (1e-3 if value == 0 else 0))
    component.set([index], [perturbed], variable.type)
    after = [component.get([j], v.type)[0] for j, v in outputs]
    return {v.name for (j, v), b, a in zip(outputs, before, after)
            if not (b == a or (isinstance(b, float) and math.isnan(b) and math.isnan(a)))}


@pytest.mark.parametrize("model", ["SslipPlant", "KneeActuator", "BipedPlant"])
def test_declared_feedthrough_is_exact(model):
    cls = COMPONENTS[model]
    inputs = [(i, v) for i, v in enumerate(cls.variables) if v.causality == INPUT]
    declared = {v.name: (set(v.depends_on) if v.depends_on is not None
                         else {name for _, name in ((i, u.name) for i, u in inputs)})
                for v in cls.variables if v.causality == OUTPUT}
    seen = {name: set() for name in declared}
    states = list(_states(cls))
    assert len(states) == len(STEPS_BETWEEN_STATES)
    for state in states:
        for i, variable in inputs:
            for output in _moved_outputs(cls, state, i, variable):
                assert variable.name in declared[output], \
                    f"{model}.{output} moves with {variable.name} but does not declare it"
                seen[output].add(variable.name)
    assert seen == declared, {name: sorted(declared[name] - seen[name]) for name in declared
                              if declared[name] != seen[name]}


@pytest.mark.parametrize("model", sorted(COMPONENTS))
def test_every_variable_is_described_beyond_its_name(model):
    cls = COMPONENTS[model]
    bare = [v.name for v in cls.variables
            if v.description.strip().lower() in (v.name.lower(), v.name.replace("_", " ").lower())
            or len(v.description.split()) < 2]
    assert not bare, f"{model}: descriptions that only repeat the name: {bare}"
