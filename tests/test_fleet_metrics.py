"""Fleet-management metrics (issue 12): what the record keeps, the reconfiguration time and
collisions after each event on planted traces, a real run through evaluate, and the
default-config metrics unchanged."""

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import baselines
from baselines.evaluation.catalog import CATALOG, FLEET_KEYS
from baselines.evaluation.harness import main as evaluate_main
from baselines.evaluation.metrics import (
    episode_values,
    fleet_metrics,
    reconfiguration,
    reconfiguration_metrics,
)
from baselines.evaluation.rollout import rollout
from fleet_env.config import make_config
from fleet_env.fleet import ARRIVE, FAIL, FAILED, LIVE, SWITCH
from fleet_env.recording import EpisodeRecord

DATA = Path(__file__).parent / "data"
FAILURE = {"task": "follower_failure", "localization": "truth", "max_cycles": 1300}  # 60 s


@pytest.fixture(scope="module")
def failure_record():
    config = make_config(**FAILURE)
    return rollout(config, baselines.make_policy("pf_fbl_ff", config), [0, 1])


# ---------------------------------------------------------------------- the record
def test_fleet_record_keeps_statuses_and_events(failure_record, tmp_path):
    r = failure_record
    assert r.fleet_managed and r.status.shape == (2, r.n_steps + 1, 5)
    np.testing.assert_array_equal(r.events(1), [[1200, FAIL, 2]])
    assert (r.status[:, :1200] == LIVE).all()
    assert (r.status[:, 1200:, 2] == FAILED).all()
    assert (r.status[:, 1200:, [0, 1, 3, 4]] == LIVE).all()
    assert r.live()[:, 1200:, 2].sum() == 0
    one = r.select([1])
    np.testing.assert_array_equal(one.status[0], r.status[1])
    back = EpisodeRecord.load(r.save(tmp_path / "fleet"))
    for name in ("status", "event_step", "event_kind", "event_follower"):
        np.testing.assert_array_equal(getattr(back, name), getattr(r, name), err_msg=name)


def test_default_record_has_no_fleet_fields():
    r = EpisodeRecord.load(DATA / "default_record.npz")
    assert not r.fleet_managed and r.live().all() and r.events(0).shape == (0, 3)
    assert not set(episode_values(r)) & set(FLEET_KEYS)
    with pytest.raises(ValueError, match="fleet-managed"):
        fleet_metrics(r)


def test_default_config_metrics_are_those_of_the_old_code():
    """tests/data holds a default-config record and every metric the code before fleet
    management (its commit in the file) computed from it: the values must not move."""
    golden = json.loads((DATA / "default_record_metrics.json").read_text())["values"]
    values = episode_values(EpisodeRecord.load(DATA / "default_record.npz"))
    assert set(values) == set(golden)
    for key, expected in golden.items():
        np.testing.assert_array_equal(values[key], np.array(expected), err_msg=key)


# ---------------------------------------------------------------------- planted traces
def test_reconfiguration_time_on_planted_traces():
    time = np.arange(11) * 0.5
    error = np.zeros((3, 11))
    error[0, [2, 4]] = 2.0          # dips below at 3, above again at 4: settled from 5 on
    error[1, [2, 3]] = 2.0          # settled at 4, before the next event at 6
    error[1, 6:] = 2.0              # above to the end: never settles
    steps = np.array([[2, -1], [2, 6], [3, 12]])   # env 2: never above; an event past the end
    collisions = np.zeros((3, 11), dtype=int)
    collisions[0, [2, 3, 5, 6]] = 1        # 2 (the event's own index) and 6 are outside
    collisions[1, [3, 4, 5, 7, 10]] = [1, 2, 4, 1, 1]
    duration, hits = reconfiguration(time, error, steps, collisions, threshold=1.0)
    np.testing.assert_array_equal(duration, [[1.5, np.nan], [1.0, np.inf], [0.0, np.nan]])
    np.testing.assert_array_equal(hits, [[2, np.nan], [3, 2], [0, np.nan]])


def test_simultaneous_events_share_their_window():
    time = np.arange(6) * 1.0
    error = np.array([[0, 0, 5, 5, 0, 0.0]])
    duration, _ = reconfiguration(time, error, np.array([[2, 2]]), np.zeros((1, 6)), 1.0)
    np.testing.assert_array_equal(duration, [[2.0, 2.0]])


def _planted(record, error, events, failed_error=0.0):
    """``record`` with a planted formation-error trace for every live follower, ``events``
    ((step, kind, follower) rows, the same for every env) and a failed follower's error."""
    b, t1, n = record.status.shape
    fe = np.broadcast_to(np.asarray(error, dtype=float)[..., None], (b, t1, n)).copy()
    fe[record.status != LIVE] = failed_error
    rows = np.broadcast_to(np.asarray(events, dtype=np.int64), (b,) + np.shape(events))
    metrics = {**record.metrics, "formation_error": fe}
    return replace(record, metrics=metrics, event_step=rows[..., 0].copy(),
                   event_kind=rows[..., 1].copy(), event_follower=rows[..., 2].copy())


def test_reconfiguration_metrics_per_kind_over_live_followers(failure_record):
    r = failure_record
    side, dt = r.side, r.control_dt
    error = np.full((2, r.n_steps + 1), 0.01 * side)
    error[0, 1200:1260] = 0.2 * side         # env 0 settles 60 steps after the failure
    error[1, 1200:] = 0.2 * side             # env 1 never does
    # a huge error on the failed robot must not count: it is not in the fleet
    planted = _planted(r, error, [[1200, FAIL, 2]], failed_error=100.0)
    values = reconfiguration_metrics(planted)
    np.testing.assert_allclose(values["reconfiguration_time_failure"], [60 * dt, np.inf])
    np.testing.assert_allclose(values["reconfiguration_time"], [60 * dt, np.inf])
    assert "reconfiguration_time_switch" not in values
    np.testing.assert_allclose(planted.fleet_rms("formation_error")[:, -1],
                               0.2 * side * np.array([0.05, 1]))


def test_reconfiguration_time_mean_over_kinds(failure_record):
    r = failure_record
    error = np.full((2, r.n_steps + 1), 0.0)
    error[:, 400:440] = 1.0                  # 40 steps after a "switch" at 400
    error[:, 1200:1220] = 1.0                # 20 steps after the failure
    planted = _planted(r, error, [[400, SWITCH, -1], [1200, FAIL, 2]])
    values = reconfiguration_metrics(planted)
    dt = r.control_dt
    np.testing.assert_allclose(values["reconfiguration_time_switch"], 40 * dt)
    np.testing.assert_allclose(values["reconfiguration_time_failure"], 20 * dt)
    np.testing.assert_allclose(values["reconfiguration_time"], 30 * dt)
    assert "reconfiguration_time_arrival" not in values and ARRIVE not in planted.event_kind


def test_collisions_during_reconfiguration_are_counted(failure_record):
    r = failure_record
    error = np.zeros((2, r.n_steps + 1))
    error[:, 1200:1250] = 1.0                # settled at index 1250
    collisions = np.zeros_like(r.step_infos["collisions"])    # step k reaches index k + 1
    collisions[0, [1199, 1210, 1249], 0] = 1       # indices 1200 (not after), 1211, 1250
    collisions[0, 1210, 3] = 1                     # a second follower at index 1211
    collisions[1, 1250, 1] = 1                     # index 1251: after the settling
    planted = _planted(r, error, [[1200, FAIL, 2]])
    planted = replace(planted, step_infos={**r.step_infos, "collisions": collisions})
    values = reconfiguration_metrics(planted)
    np.testing.assert_array_equal(values["reconfiguration_collisions"], [3, 0])
    np.testing.assert_array_equal(values["reconfiguration_collisions_failure"], [3, 0])


def test_failed_robot_is_left_out_of_safety_and_effort(failure_record):
    r = failure_record
    torques = r.torques.copy()
    torques[:, 1200:, 2] = r.torque_limit         # commanded, ignored by the simulator
    values = episode_values(replace(r, torques=torques))
    np.testing.assert_array_equal(values["effort"], episode_values(r)["effort"])
    assert np.isnan(values["phase_drift"]).all() and np.isnan(values["w_rise"]).all()
    assert (values["min_distance_ff"] > 0).all()   # the failed robot's zero row is no distance


# ---------------------------------------------------------------------- through evaluate
def test_fleet_task_through_evaluate_gives_finite_numbers(tmp_path, capsys):
    result = baselines.evaluate(["pf_fbl_ff"], task="follower_arrival", dynamics="known",
                                seeds=[0, 1], localization="truth", max_cycles=1800)
    case = result.cases[0]
    assert (case.task, case.n_followers, case.scenario) == ("follower_arrival", 5, "thesis_s2")
    values = result.result(case, "C1-FF").values
    for key in ("formation_rms_moving", "reconfiguration_time_arrival",
                "reconfiguration_collisions", "collision_steps", "effort",
                "broadcast_age_mean"):
        assert np.isfinite(values[key]).all(), key
    assert (values["reconfiguration_time_arrival"] > 0).all()
    assert set(values) <= set(CATALOG)
    assert "t_r arrival [s]" in result.markdown() and "follower_arrival" in result.markdown()


def test_evaluate_job_takes_a_task_and_checks_it(capsys):
    with pytest.raises(SystemExit) as exit_info:
        evaluate_main(["--task", "no_such_task", "--out", "unused"])
    assert exit_info.value.code == 2 and "no_such_task" in capsys.readouterr().err
    with pytest.raises(ValueError, match="unknown task"):
        baselines.evaluate(["pf_fbl"], task="no_such_task", seeds=[0])


def test_evaluation_config_honours_the_task():
    seen = []

    def spy(config):
        seen.append(config)
        return baselines.make_policy("pf_fbl_ff", config)

    baselines.evaluate({"spy": spy}, task="follower_failure", dynamics="known", seeds=[0],
                       localization="truth", max_cycles=1250, keep_records=0)
    assert seen[0].fleet.failures == ((60.0, 2),) and seen[0].n_followers == 5


def test_fleet_figure_marks_every_event(failure_record):
    from fleet_env.render.plots import plot_fleet_events

    fig = plot_fleet_events({"C1-FF": failure_record})
    paths, errors = fig.axes[:2]
    assert [h.get_label() for h in paths.get_legend().legend_handles][-1] == "failure"
    lines = [line for line in errors.get_lines() if line.get_linestyle() == ":"]
    assert len(lines) == 1 and lines[0].get_xdata()[0] == pytest.approx(60.0)
    with pytest.raises(ValueError, match="non-empty mapping"):
        plot_fleet_events({})
