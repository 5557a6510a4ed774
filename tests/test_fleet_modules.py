"""The fleet-management building blocks of issue 12 (fleet_env/fleet), docs/fleet_management.md.

Shapes against their geometric promises (§F.1), the assignment against brute force (§F.2),
the settings' checks field by field (§F.3) and the event timeline (§F.4).
"""

import itertools
import math

import numpy as np
import pytest

from fleet_env.fleet import (ABSENT, ARRIVE, ASSIGNMENTS, FAIL, FAILED, FORMATIONS, LIVE,
                             SLOT_SHAPES, SWITCH, Event, FleetManagement, assign_slots,
                             check_slot_array, episode_events, initial_status, slot_offsets)
from fleet_env.validation import FieldTypeError

TOL = 1e-12


def _distances(points):
    delta = points[:, None, :] - points[None, :, :]
    return np.hypot(delta[..., 0], delta[..., 1])


# --- §F.1 slot shapes ----------------------------------------------------------------------

def test_names():
    assert SLOT_SHAPES == ("line", "column", "wedge", "grid")
    assert FORMATIONS == ("polygon", "line", "column", "wedge", "grid")
    assert ASSIGNMENTS == ("hungarian", "fixed")
    assert (SWITCH, FAIL, ARRIVE) == (0, 1, 2) and (ABSENT, LIVE, FAILED) == (0, 1, 2)


@pytest.mark.parametrize("side", [1.5, 0.7])
@pytest.mark.parametrize("n", range(1, 13))
@pytest.mark.parametrize("shape", SLOT_SHAPES)
def test_every_shape_keeps_its_geometric_promises(shape, n, side):
    slots = slot_offsets(shape, n, side)
    assert slots.shape == (n, 2) and slots.dtype == np.float64
    assert np.all(slots[:, 0] <= 0.0)                                     # behind or beside
    assert np.all(np.hypot(slots[:, 0], slots[:, 1]) >= side * (1 - TOL))  # clear of the leader
    d = _distances(slots)[np.triu_indices(n, 1)]
    assert np.all(d >= side * (1 - TOL))                                  # no two closer than L
    assert np.array_equal(slots, slot_offsets(shape, n, side))            # deterministic


def _neighbour_pairs(shape, n):
    """Pairs that the shape's definition makes neighbours (exactly L apart)."""
    if shape in ("line", "column"):
        return [(k, k + 1) for k in range(n - 1)]
    if shape == "wedge":
        return [(k, k + 2) for k in range(n - 2)]
    columns = math.ceil(math.sqrt(n))
    return [(k, k + 1) for k in range(n - 1) if (k + 1) % columns != 0]


@pytest.mark.parametrize("n", range(1, 13))
@pytest.mark.parametrize("shape", SLOT_SHAPES)
def test_neighbouring_slots_are_exactly_one_side_apart(shape, n):
    side = 1.3
    slots = slot_offsets(shape, n, side)
    d = _distances(slots)
    for i, j in _neighbour_pairs(shape, n):
        assert d[i, j] == pytest.approx(side, rel=TOL), (i, j)
    # the front row is at x = -L (line, grid), the front slots exactly L from the leader
    # (column, wedge)
    if shape in ("line", "grid"):
        assert slots[:, 0].max() == -side
    else:
        front = slots[:min(n, 2)] if shape == "wedge" else slots[:1]
        np.testing.assert_allclose(np.hypot(front[:, 0], front[:, 1]), side, rtol=TOL)


@pytest.mark.parametrize("n", range(1, 13))
def test_line_and_column(n):
    line, column = slot_offsets("line", n, 2.0), slot_offsets("column", n, 2.0)
    np.testing.assert_array_equal(line[:, 0], -2.0)
    assert line[:, 1].sum() == pytest.approx(0.0, abs=TOL)                 # centred
    assert np.all(np.diff(line[:, 1]) < 0)                                # left to right
    np.testing.assert_array_equal(column, np.stack((-2.0 * np.arange(1, n + 1), np.zeros(n)), 1))


@pytest.mark.parametrize("n", range(1, 13))
def test_wedge_is_a_symmetric_v_with_the_leader_at_its_apex(n):
    side = 1.5
    slots = slot_offsets("wedge", n, side)
    # every slot on a 45 deg arm behind the leader: |y| = -x
    np.testing.assert_allclose(np.abs(slots[:, 1]), -slots[:, 0], rtol=TOL)
    assert np.all(slots[0::2, 1] > 0) and np.all(slots[1::2, 1] < 0)    # left, right, left ...
    pairs = n // 2
    np.testing.assert_array_equal(slots[1:2 * pairs:2, 1], -slots[0:2 * pairs:2, 1])  # mirrors
    np.testing.assert_array_equal(slots[1:2 * pairs:2, 0], slots[0:2 * pairs:2, 0])
    arm = np.hypot(slots[:, 0], slots[:, 1])
    np.testing.assert_allclose(arm, side * (np.arange(n) // 2 + 1), rtol=TOL)


@pytest.mark.parametrize("n", range(1, 13))
def test_grid_rows(n):
    side = 1.0
    slots = slot_offsets("grid", n, side)
    columns = math.ceil(math.sqrt(n))
    rows = [slots[r:r + columns] for r in range(0, n, columns)]
    assert len(rows) == math.ceil(n / columns)
    for r, row in enumerate(rows):
        np.testing.assert_array_equal(row[:, 0], -(r + 1) * side)
        assert row[:, 1].sum() == pytest.approx(0.0, abs=TOL)             # centred
        assert len(row) == columns or r == len(rows) - 1                  # only the last short


def test_known_slots():
    s = math.sqrt(0.5)
    np.testing.assert_allclose(slot_offsets("wedge", 3, 2.0),
                               [[-2 * s, 2 * s], [-2 * s, -2 * s], [-4 * s, 4 * s]])
    np.testing.assert_allclose(slot_offsets("grid", 5, 1.0),
                               [[-1, 1], [-1, 0], [-1, -1], [-2, 0.5], [-2, -0.5]])
    np.testing.assert_allclose(slot_offsets("line", 2, 1.0), [[-1, 0.5], [-1, -0.5]])


@pytest.mark.parametrize("args, field", [
    (("polygon", 3, 1.0), "shape"), (("star", 3, 1.0), "shape"), (("line", 0, 1.0), "n"),
    (("line", 2.0, 1.0), "n"), (("line", 3, 0.0), "side"), (("line", 3, float("nan")), "side"),
])
def test_slot_offsets_rejects_bad_arguments(args, field):
    with pytest.raises(ValueError, match=f"invalid {field}"):
        slot_offsets(*args)


def test_check_slot_array_returns_a_hashable_tuple():
    slots = check_slot_array("formation", np.array([[-1.0, 1.0], [-1.0, -1.0], [-2, 0]]), 3, 0.5)
    assert slots == ((-1.0, 1.0), (-1.0, -1.0), (-2.0, 0.0))
    assert all(type(v) is float for pair in slots for v in pair)
    hash(slots)
    assert check_slot_array("x", [[-1, 0], [0, 1]], 2, 0.5) == ((-1.0, 0.0), (0.0, 1.0))
    named = slot_offsets("wedge", 6, 1.5)       # every named shape passes its own check
    assert check_slot_array("formation", named, 6, 1.5) == tuple(map(tuple, named.tolist()))


@pytest.mark.parametrize("slots, message", [
    ([[-1, 0], [-2, 0]], r"shape \(3, 2\)"),                        # too few
    ([[-1, 0], [-2, 0], [-3, 0], [-4, 0]], r"shape \(3, 2\)"),      # too many
    (np.zeros((3, 3)), r"shape \(3, 2\)"),
    ([[-1, 0, 0], [-2, 0, 0], [-3, 0, 0]], "pairs"),
    ([[-1, 0], [-2, 0], [float("inf"), 0]], "slot 2 must be finite"),
    ([[-1, 0], [-2, 0], [-1, 0]], "slots 0 and 2 coincide"),
    ([[-1, 0], [-2, 0], [-2.3, 0]], "slots 1 and 2 are 0.3 m apart"),
    ([[-1, 0], [0.2, 0.1], [-3, 0]], "slot 1 is .* from the leader"),
    ([[True, 0], [-2, 0], [-3, 0]], "pairs"),
    ("line", "pairs"),
])
def test_check_slot_array_names_the_field_and_the_slots(slots, message):
    with pytest.raises(ValueError, match=f"invalid my_slots: .*{message}"):
        check_slot_array("my_slots", slots, 3, 0.5)


# --- §F.2 assignment -----------------------------------------------------------------------

def _brute_force(positions, slots):
    m, k = len(positions), len(slots)
    d = np.hypot(*(positions[:, None, :] - slots[None, :, :]).transpose(2, 0, 1))
    best = min(itertools.permutations(range(k), m), key=lambda p: d[np.arange(m), p].sum())
    return np.array(best), d[np.arange(m), best].sum()


@pytest.mark.parametrize("k", range(1, 8))
def test_hungarian_is_optimal_against_brute_force(k, rng):
    for m in sorted({1, k - 1, k} - {0}):
        for _ in range(4):
            positions = rng.uniform(-5, 5, size=(m, 2))
            slots = rng.uniform(-5, 5, size=(k, 2))
            sigma = assign_slots(positions, slots, "hungarian")
            assert sigma.shape == (m,) and sigma.dtype == np.int64
            assert len(set(sigma.tolist())) == m and sigma.min() >= 0 and sigma.max() < k
            best, cost = _brute_force(positions, slots)
            total = np.hypot(*(positions - slots[sigma]).T).sum()
            assert total == pytest.approx(cost, rel=1e-12)
            np.testing.assert_array_equal(sigma, best)   # random costs: the optimum is unique


def test_fixed_keeps_index_order(rng):
    positions, slots = rng.normal(size=(4, 2)), rng.normal(size=(6, 2))
    np.testing.assert_array_equal(assign_slots(positions, slots, "fixed"), np.arange(4))
    assert assign_slots(positions, slots, "fixed").dtype == np.int64


def test_fixed_and_hungarian_differ_on_a_planted_crossing():
    """Two followers standing at each other's slot: fixed makes them cross, Hungarian swaps."""
    slots = np.array([[-1.0, 1.0], [-1.0, -1.0]])
    positions = slots[::-1] + 0.01
    np.testing.assert_array_equal(assign_slots(positions, slots, "fixed"), [0, 1])
    np.testing.assert_array_equal(assign_slots(positions, slots, "hungarian"), [1, 0])


def test_no_follower_left_gives_an_empty_assignment():
    for method in ASSIGNMENTS:
        sigma = assign_slots(np.zeros((0, 2)), np.ones((3, 2)), method)
        assert sigma.shape == (0,) and sigma.dtype == np.int64


@pytest.mark.parametrize("positions, slots, method, field", [
    (np.zeros((3, 2)), np.zeros((2, 2)), "hungarian", "slots"),       # m > k
    (np.zeros((3, 2)), np.zeros((2, 2)), "fixed", "slots"),
    (np.zeros((2, 2)), np.zeros((2, 2)), "greedy", "method"),
    (np.zeros((2, 3)), np.zeros((2, 2)), "hungarian", "positions"),
    (np.zeros(2), np.zeros((2, 2)), "hungarian", "positions"),
    (np.zeros((2, 2)), np.zeros((2, 2, 1)), "hungarian", "slots"),
    (np.array([[0.0, np.nan], [1, 1]]), np.zeros((2, 2)), "hungarian", "positions"),
])
def test_assign_slots_rejects_bad_input(positions, slots, method, field):
    with pytest.raises(ValueError, match=f"invalid {field}"):
        assign_slots(positions, slots, method)


# --- §F.3 settings -------------------------------------------------------------------------

def test_defaults_are_todays_behaviour():
    fleet = FleetManagement()
    assert fleet.is_default and fleet.perfect_link
    assert not fleet.uses_slots and not fleet.has_events
    assert fleet.delay_steps(0.05) == 0 and fleet.period_steps(0.05) == 1
    hash(fleet)
    assert not FleetManagement(neighbor_noise=0.01).is_default


def test_lists_and_numpy_scalars_are_stored_canonically():
    fleet = FleetManagement(
        formation=np.array([[-1.0, 1.0], [-1.0, -1.0]]),
        formation_schedule=[[np.float32(10), "line"], [20, [[-1, 0], [-2, 0]]]],
        failures=[[30, np.int64(1)]], arrivals=[(5, 0)], failure_rate=np.float64(0.001),
        broadcast_delay=np.float32(0.5), broadcast_dropout=0.2, broadcast_period=1)
    assert fleet.formation == ((-1.0, 1.0), (-1.0, -1.0))
    assert fleet.formation_schedule == ((10.0, "line"), (20.0, ((-1.0, 0.0), (-2.0, 0.0))))
    assert fleet.failures == ((30.0, 1),) and type(fleet.failures[0][1]) is int
    assert fleet.arrivals == ((5.0, 0),)
    assert type(fleet.broadcast_delay) is float and fleet.broadcast_period == 1.0
    hash(fleet)
    assert fleet.uses_slots and fleet.has_events and not fleet.perfect_link
    assert not fleet.is_default
    assert fleet.delay_steps(0.05) == 10 and fleet.period_steps(0.05) == 20
    assert FleetManagement(broadcast_period=0.01).period_steps(0.05) == 1


@pytest.mark.parametrize("kwargs, expected", [
    ({"formation": "wedge"}, (True, False, True)),
    ({"formation_schedule": ((5, "polygon"),)}, (False, True, True)),
    ({"formation_schedule": ((5, "grid"),)}, (True, True, True)),
    ({"failures": ((5, 0),)}, (False, True, True)),
    ({"arrivals": ((5, 0),)}, (False, True, True)),
    ({"failure_rate": 0.01}, (False, True, True)),
    ({"broadcast_delay": 0.1}, (False, False, False)),
    ({"broadcast_dropout": 0.1}, (False, False, False)),
    ({"broadcast_period": 0.05}, (False, False, False)),
])
def test_derived_flags(kwargs, expected):
    fleet = FleetManagement(**kwargs)
    assert (fleet.uses_slots, fleet.has_events, fleet.perfect_link) == expected
    assert not fleet.is_default


@pytest.mark.parametrize("kwargs, field", [
    ({"formation": "star"}, "formation"),
    ({"formation": 3}, "formation"),
    ({"formation": [[-1, 0], [-2]]}, "formation"),
    ({"formation": [[-1, float("nan")]]}, "formation"),
    ({"formation": [[True, 1.0]]}, "formation"),
    ({"formation": []}, "formation"),
    ({"slot_assignment": "greedy"}, "slot_assignment"),
    ({"formation_schedule": ((0.0, "line"),)}, r"formation_schedule\[0\] time"),
    ({"formation_schedule": ((-1.0, "line"),)}, r"formation_schedule\[0\] time"),
    ({"formation_schedule": ((2.0, "line"), (2.0, "wedge"))}, r"formation_schedule\[1\] time"),
    ({"formation_schedule": ((3.0, "line"), (2.0, "wedge"))}, r"formation_schedule\[1\] time"),
    ({"formation_schedule": ((3.0, "hexagon"),)}, r"formation_schedule\[0\]"),
    ({"formation_schedule": ((True, "line"),)}, r"formation_schedule\[0\] time"),
    ({"formation_schedule": "line"}, "formation_schedule"),
    ({"formation_schedule": ((1.0, "line", 2),)}, "formation_schedule"),
    ({"failures": ((0.0, 1),)}, r"failures\[0\] time"),
    ({"failures": ((1.0, -1),)}, r"failures\[0\] follower"),
    ({"failures": ((1.0, 1.0),)}, r"failures\[0\] follower"),
    ({"failures": ((1.0, True),)}, r"failures\[0\] follower"),
    ({"failures": ((1.0, 1), (2.0, 1))}, r"failures\[1\]: follower 1 appears twice"),
    ({"failures": (1.0, 1)}, "failures"),
    ({"arrivals": ((0.0, 1),)}, r"arrivals\[0\] time"),
    ({"arrivals": ((1.0, 2), (3.0, 2))}, r"arrivals\[1\]: follower 2 appears twice"),
    ({"arrivals": ((5.0, 2),), "failures": ((4.0, 2),)},
     r"failures\[0\]: follower 2 must fail after it arrives"),
    ({"arrivals": ((5.0, 2),), "failures": ((5.0, 2),)}, r"failures\[0\]"),
    ({"failure_rate": -0.1}, "failure_rate"),
    ({"failure_rate": float("inf")}, "failure_rate"),
    ({"broadcast_delay": -0.1}, "broadcast_delay"),
    ({"broadcast_delay": True}, "broadcast_delay"),
    ({"broadcast_dropout": 1.0}, "broadcast_dropout"),
    ({"broadcast_dropout": 1.5}, "broadcast_dropout"),
    ({"broadcast_dropout": -0.01}, "broadcast_dropout"),
    ({"broadcast_period": 0.0}, "broadcast_period"),
    ({"broadcast_period": "1"}, "broadcast_period"),
    ({"neighbor_noise": -1.0}, "neighbor_noise"),
])
def test_bad_settings_raise_naming_the_field(kwargs, field):
    with pytest.raises(ValueError, match=f"invalid {field}"):
        FleetManagement(**kwargs)


def test_type_errors_are_field_type_errors():
    with pytest.raises(FieldTypeError):
        FleetManagement(broadcast_delay=True)
    with pytest.raises(TypeError):
        FleetManagement(formation_side=1.0)    # unknown field


def test_valid_events_pass_check_against():
    fleet = FleetManagement(formation=[[-1, 1], [-1, -1], [-2, 0]],
                            formation_schedule=((10, "line"), (20, [[-1, 0], [-2, 0], [-3, 0]])),
                            failures=((60, 2),), arrivals=((1, 0),), broadcast_delay=60)
    fleet.check_against(3, 60.0, 0.05, 0.5)     # times at exactly the duration are inside


@pytest.mark.parametrize("kwargs, field", [
    ({"failures": ((60.01, 1),)}, r"failures\[0\] time"),
    ({"arrivals": ((61, 1),)}, r"arrivals\[0\] time"),
    ({"formation_schedule": ((5, "line"), (70, "wedge"))}, r"formation_schedule\[1\] time"),
    ({"failures": ((1, 3),)}, r"failures\[0\] follower"),
    ({"arrivals": ((1, 0), (2, 7))}, r"arrivals\[1\] follower"),
    ({"formation": [[-1, 0], [-2, 0]]}, r"formation: must have shape \(3, 2\)"),
    ({"formation": [[-1, 0], [-2, 0], [-1, 0]]}, "formation: slots 0 and 2 coincide"),
    ({"formation": [[-1, 0], [-2, 0], [-2.1, 0]]}, "formation: slots 1 and 2 are"),
    ({"formation": [[-0.2, 0], [-2, 0], [-3, 0]]}, "formation: slot 0 is"),
    ({"formation_schedule": ((5, [[-1, 0], [-2, 0]]),)},
     r"formation_schedule\[0\]: must have shape \(3, 2\)"),
    ({"formation_schedule": ((5, "line"), (6, [[-1, 0], [-1, 0], [-3, 0]]))},
     r"formation_schedule\[1\]: slots 0 and 1 coincide"),
    ({"broadcast_delay": 60.5}, "broadcast_delay"),
])
def test_check_against_names_the_field(kwargs, field):
    fleet = FleetManagement(**kwargs)
    with pytest.raises(ValueError, match=f"invalid {field}"):
        fleet.check_against(3, 60.0, 0.05, 0.5)


@pytest.mark.parametrize("args, field", [
    ((1.5, 60.0, 0.05, 0.5), "n_followers"), ((3, 0.0, 0.05, 0.5), "duration"),
    ((3, 60.0, 0.0, 0.5), "control_dt"), ((3, 60.0, 0.05, -1.0), "collision_distance"),
])
def test_check_against_checks_its_arguments(args, field):
    with pytest.raises(ValueError, match=f"invalid {field}"):
        FleetManagement(formation=[[-1, 0], [-2, 0], [-3, 0]]).check_against(*args)


# --- §F.4 events ---------------------------------------------------------------------------

def test_events_are_sorted_by_step_then_arrivals_failures_switches():
    fleet = FleetManagement(formation_schedule=((1.0, "line"), (3.0, "wedge")),
                            failures=((1.0, 2), (1.0, 0), (2.0, 1)), arrivals=((1.02, 3),))
    events = episode_events(fleet, 4, 100, 0.05, None)
    assert events == (Event(20, ARRIVE, 3), Event(20, FAIL, 0), Event(20, FAIL, 2),
                      Event(20, SWITCH, -1, "line"), Event(40, FAIL, 1),
                      Event(60, SWITCH, -1, "wedge"))
    assert all(isinstance(e.step, int) for e in events)


def test_steps_are_rounded_clamped_and_cut_at_the_episode_end():
    fleet = FleetManagement(failures=((0.01, 0), (0.074, 1), (0.076, 2), (5.0, 3)),
                            formation_schedule=((5.05, "line"),))
    events = episode_events(fleet, 4, 100, 0.05, None)
    # 0.01 s -> step 0, clamped to 1; 0.074 -> 1.48 -> 1; 0.076 -> 1.52 -> 2; 5.0 -> 100 (the
    # last step, kept); 5.05 s -> step 101, after the episode: dropped
    assert [(e.step, e.follower) for e in events] == [(1, 0), (1, 1), (2, 2), (100, 3)]


def test_two_switches_rounded_to_one_step_keep_schedule_order():
    fleet = FleetManagement(formation_schedule=((1.0, "line"), (1.01, "grid")))
    events = episode_events(fleet, 3, 100, 0.05, None)
    assert [e.formation for e in events] == ["line", "grid"] and events[0].step == events[1].step


def test_random_failures_follow_the_seed_and_draw_exactly_n():
    fleet = FleetManagement(failure_rate=0.02, failures=((3.0, 1),), arrivals=((10.0, 2),))
    n, dt = 5, 0.05
    a = episode_events(fleet, n, 100_000, dt, np.random.default_rng(7))
    b = episode_events(fleet, n, 100_000, dt, np.random.default_rng(7))
    c = episode_events(fleet, n, 100_000, dt, np.random.default_rng(8))
    assert a == b and a != c
    # the reference: one exponential per follower in index order
    draws = np.random.default_rng(7).exponential(1 / 0.02, size=n)
    expected = {0: draws[0], 1: 3.0, 2: 10.0 + draws[2], 3: draws[3], 4: draws[4]}
    fails = {e.follower: e.step for e in a if e.kind == FAIL}
    assert fails == {j: max(1, round(t / dt)) for j, t in expected.items()}
    # exactly n draws, whatever the schedule: the stream continues where the reference's does
    rng, reference = np.random.default_rng(7), np.random.default_rng(7)
    episode_events(fleet, n, 100_000, dt, rng)
    reference.exponential(size=n)
    assert rng.random() == reference.random()


def test_random_failures_after_the_episode_give_no_event():
    fleet = FleetManagement(failure_rate=1e-6)
    assert episode_events(fleet, 3, 100, 0.05, np.random.default_rng(0)) == ()
    fleet = FleetManagement(failure_rate=1e3)             # everyone fails at once
    events = episode_events(fleet, 3, 100, 0.05, np.random.default_rng(0))
    assert [(e.step, e.kind, e.follower) for e in events] == [(1, FAIL, j) for j in range(3)]


def test_rng_is_required_only_with_random_failures():
    with pytest.raises(ValueError, match="invalid rng"):
        episode_events(FleetManagement(failure_rate=0.1), 3, 100, 0.05, None)
    assert episode_events(FleetManagement(failures=((1, 0),)), 3, 100, 0.05, None)


@pytest.mark.parametrize("args, field", [
    ((2, 100, 0.05), r"failures\[0\] follower"), ((3, 0, 0.05), "n_steps"),
    ((3, 100, 0.0), "control_dt"), ((0, 100, 0.05), "n_followers"),
])
def test_episode_events_checks_its_arguments(args, field):
    with pytest.raises(ValueError, match=f"invalid {field}"):
        episode_events(FleetManagement(failures=((1, 2),)), *args, None)


def test_initial_status():
    fleet = FleetManagement(arrivals=((5, 1), (8, 3)), failures=((2, 0),))
    status = initial_status(fleet, 4)
    assert status.dtype == np.int8
    np.testing.assert_array_equal(status, [LIVE, ABSENT, LIVE, ABSENT])
    np.testing.assert_array_equal(initial_status(FleetManagement(), 3), [LIVE] * 3)
    with pytest.raises(ValueError, match=r"invalid arrivals\[1\] follower"):
        initial_status(fleet, 3)
