"""Codes of the plants' integer outputs, shared by the S-SLIP (docs/sslip.md) and the biped
(docs/biped.md) and by everything that reads them: ``phase``, ``stance_leg``,
``leading_leg``.

Phase: 1 single support, 2 double support, 3 flight, 4 fallen, 5 stopped (S-SLIP only:
backwards, or a step without VLO). Legs are physical: 0 left, 1 right (−1: none);
``LEGS[leg]`` names a leg in variable names (``contact_left``, ``zeta_right``, …).
"""

PHASE_SS, PHASE_DS, PHASE_FLIGHT, PHASE_FALLEN, PHASE_STOPPED = 1, 2, 3, 4, 5
LEFT, RIGHT = 0, 1
LEGS = ("left", "right")
