"""Controllers whose whole state is plain, immutable data (numbers, tuples, frozen records).

A shallow copy of such a controller is a complete and independent one: a sample updates a
copy (plant.component.SampledController), and the committed controllers kept for rollback
are never changed in place.
"""


class PlainState:
    """Mixin: ``copy.copy`` and ``copy.deepcopy`` copy the attribute dict, nothing deeper."""

    def __copy__(self):
        twin = object.__new__(type(self))
        twin.__dict__.update(self.__dict__)
        return twin

    def __deepcopy__(self, memo):
        return self.__copy__()
