"""Fleet management building blocks (issue 12), docs/fleet_management.md.

Models layer: pure numpy/scipy functions and frozen settings, no simulator state. The
package may import numpy, scipy and :mod:`fleet_env.validation`, :mod:`fleet_env.geometry`
and :mod:`fleet_env.formation` only (``tests/test_layering.py`` enforces it); the kernel,
the simulator and the tasks build on it.

* :mod:`~fleet_env.fleet.shapes`: the slot shapes in the leader's body frame, slot-array
  checks (§F.1);
* :mod:`~fleet_env.fleet.assignment`: followers to slots, Hungarian or fixed (§F.2);
* :mod:`~fleet_env.fleet.settings`: the :class:`FleetManagement` config block (§F.3);
* :mod:`~fleet_env.fleet.events`: an episode's switches, failures and arrivals in env
  steps, and the followers' status at reset (§F.4).
"""

from fleet_env.fleet.assignment import ASSIGNMENTS, assign_slots
from fleet_env.fleet.events import (ABSENT, ARRIVE, FAIL, FAILED, LIVE, SWITCH, Event,
                                    episode_events, initial_status)
from fleet_env.fleet.settings import FleetManagement
from fleet_env.fleet.shapes import (FORMATIONS, SLOT_SHAPES, check_slot_array, slot_offsets,
                                    slot_pairs)

__all__ = [
    "ABSENT", "ARRIVE", "ASSIGNMENTS", "Event", "FAIL", "FAILED", "FORMATIONS",
    "FleetManagement", "LIVE", "SLOT_SHAPES", "SWITCH", "assign_slots", "check_slot_array",
    "episode_events", "initial_status", "slot_offsets", "slot_pairs",
]
