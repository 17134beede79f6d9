"""The instance protocol between the master and its back ends.

The master (``orchestration/master.py``) drives every instance of a system through the same
small set of calls, whatever runs behind it: an FMU through fmpy (``orchestration/fmi.py``)
or a component object in this process (``orchestration/local.py``)::

    instance.output_table()             # [(name, FMI type)] of the outputs
    instance.feedthrough_outputs()      # names of those that depend directly on an input
    instance.select_outputs(names, ft)  # read these into instance.values, in this order
    instance.read_feedthrough()         # read again only those of ``ft`` (after inputs)
    instance.connect_inputs(links)      # (input, source instance, index in source.values)
    instance.setup(start, stop); instance.set_value(name, value)
    instance.enter_initialization(); instance.exit_initialization()
    instance.pull_inputs(new_point); instance.step(t, h); instance.read_outputs()
    snapshot = instance.get_state(previous=None)   # previous: a snapshot to take into
    instance.set_state(snapshot); instance.free_state(snapshot)
    instance.close()

with the attributes ``name``, ``log`` (lines the instance logged), ``values`` (the outputs
last read), ``has_inputs``, ``holds_outputs`` (a step leaves the outputs as they were: the
master does not read them after it), ``initialized`` and ``failed_status`` (None, or the FMI status
of the call that failed). ``pull_inputs`` sets only the input groups whose values changed
since it set them, and at a ``new_point`` at least one if the instance ``holds_outputs`` (a
sampled-data component samples at every point, inputs changed or not); it returns whether it
set anything (if not, the feedthrough outputs read last still hold). A call that fails raises :class:`InstanceError`; a step after
which the instance wants to stop raises :class:`Terminated`.
"""
from __future__ import annotations

from plant.component import tuple_getter


def value_slots(positions: list[int]):
    """Where a group of values read together goes in ``instance.values``: a slice where the
    positions are consecutive (one list assignment), else the positions."""
    if positions == list(range(positions[0], positions[0] + len(positions))):
        return slice(positions[0], positions[0] + len(positions))
    return positions


def store(values: list, slots, group) -> None:
    """Put the ``group`` of values read together at its ``slots`` (see value_slots)."""
    if isinstance(slots, slice):
        values[slots] = group
    else:
        for position, value in zip(slots, group):
            values[position] = value



def by_source(links: list[tuple]) -> list[tuple]:
    """``links`` ((input, source instance, index in its values) triples) with each source
    instance's together, in the order the instances first appear (for :func:`gatherer`)."""
    order: dict = {}
    for _, source, _ in links:
        order.setdefault(source, len(order))
    return sorted(links, key=lambda link: order[link[1]])


def gatherer(sources: list[tuple]):
    """A function () -> the current values at ``sources`` ((source instance, index in its
    values) pairs, each instance's together: :func:`by_source`) as a tuple, with one
    itemgetter per source instance."""
    runs: list = []
    for source, index in sources:
        if runs and runs[-1][0] is source:
            runs[-1][1].append(index)
        else:
            runs.append((source, [index]))
    getters = tuple((source, tuple_getter(tuple(indices))) for source, indices in runs)
    if len(getters) == 1:
        ((source, get),) = getters
        return lambda: get(source.values)

    def gathered():
        values = ()
        for source, get in getters:
            values += get(source.values)
        return values
    return gathered


class InstanceError(RuntimeError):
    """A call on an instance failed; ``fatal`` if the instance is unusable afterwards."""

    def __init__(self, message: str, fatal: bool = False):
        super().__init__(message)
        self.fatal = fatal


class Terminated(Exception):
    """An instance ended the simulation at the end of a step (FMI: Discard + Terminated)."""
