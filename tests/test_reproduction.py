"""SPEC §7.3 metrics of batched rollouts, and the thesis-reproduction pipeline."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

import baselines
from baselines.evaluation.metrics import (
    episode_metrics,
    lyapunov_traces,
    settling_time,
    summarize,
)
from baselines.evaluation.reports.reproduction import run_reproduction
from baselines.evaluation.rollout import rollout
from fleet_env.config import make_config
from fleet_env.control import apply_filter_inverse
from fleet_env.formation import formation_potential


def test_settling_time():
    t = np.arange(6.0)
    hold = t <= 4.0
    error = np.array([[0.5, 0.2, 0.01, 0.2, 0.01, 0.0],    # last above 0.075 at t = 3
                      [0.01] * 6,                          # never above: 0
                      [0.5, 0.5, 0.5, 0.5, 0.5, 0.0]])     # above at the end of the hold
    np.testing.assert_array_equal(settling_time(t, error, hold, side=1.5), [3.0, 0.0, np.inf])


def test_summarize_is_the_student_t_interval():
    values = np.array([1.0, 2.0, 4.0, 3.5, np.inf])
    interval = summarize(values)
    finite = values[:4]
    low, high = stats.t.interval(0.95, 3, loc=finite.mean(), scale=stats.sem(finite))
    assert interval.mean == pytest.approx(finite.mean())
    assert interval.half_width == pytest.approx((high - low) / 2)
    assert (interval.count, interval.total) == (4, 5)
    assert np.isnan(summarize(np.array([np.inf])).mean)


@pytest.fixture(scope="module")
def short_run():
    config = make_config(n_followers=3, scenario="thesis_s2", hold_time=3.0, tail_time=1.0,
                         leader_speed=1.0, dynamics="unknown", localization="truth")
    return rollout(config, baselines.make_policy("nn_adaptive", config), [0, 1, 2])


def test_metrics_agree_with_the_env_infos_and_episode_records(short_run):
    m = episode_metrics(short_run)
    assert all(v.shape == (3,) for v in m.values())
    hold = short_run.time <= short_run.hold_time
    np.testing.assert_array_equal(short_run.window("hold"), hold)
    # truth localization: errors about the true leader == the simulator's infos
    infos = short_run.metrics["radius_error"][:, hold]
    np.testing.assert_allclose(m["radius_rms_hold"], np.sqrt(np.mean(infos**2, axis=(1, 2))))
    v_tilde, _ = lyapunov_traces(short_run)
    # C2's reference gains are the task's here: V~ is the infos' U + kinetic energy
    energies = (short_run.metrics["potential_energy"]
                + short_run.metrics["kinetic_energy"]).sum(axis=-1)
    np.testing.assert_allclose(v_tilde, energies, rtol=1e-9, atol=1e-12)
    for b in range(3):
        record = short_run.episode(b)
        assert m["effort"][b] == pytest.approx(record.control_cost()[0])
        np.testing.assert_array_equal(v_tilde[b], record.lyapunov()[0])
    assert np.all(m["max_output_weight_norm"] > 0)        # C2 learned something
    assert np.all(np.isfinite(m["nn_tracking_rms_moving"]))


@pytest.mark.parametrize("name, gains", [
    ("pf_fbl", {"center_gain": 20.0, "agent_gain": 30.0}),
    ("nn_adaptive", {"center_gain": 13.0, "agent_gain": 45.0})])
def test_lyapunov_traces_use_the_controllers_own_gains(name, gains):
    """SPEC §4.1/§4.3: V~ and W are the *controller's* Lyapunov functions, so U carries the
    gains the policy was built with, not the reward's (config.center_gain/agent_gain)."""
    config = make_config(n_followers=3, scenario="thesis_s2", hold_time=2.0, max_cycles=80,
                         localization="truth")
    policy = baselines.make_policy(name, config, **gains)
    record = rollout(config, policy, [0, 1])
    v_tilde, w = lyapunov_traces(record)
    p, nu = record.follower_states[..., :2], record.follower_states[..., 3:5]
    k_c, k_a = gains["center_gain"], gains["agent_gain"]
    assert (k_c, k_a) != (config.center_gain, config.agent_gain)      # premise: overridden
    u = formation_potential(p, record.estimate_position, config.circumradius,
                            config.formation_side, k_c, k_a)
    kinetic = 0.5 * np.sum(record.inertia[:, None] * nu**2, axis=(-2, -1))
    np.testing.assert_allclose(v_tilde, u + kinetic, rtol=1e-12)
    nu_ff = apply_filter_inverse(record.follower_states[..., 2],
                                 record.estimate_velocity[:, :, None], config.robot.offset)
    np.testing.assert_allclose(w, u + 0.5 * np.sum(record.inertia[:, None] * (nu - nu_ff)**2,
                                                   axis=(-2, -1)), rtol=1e-12)
    # and the reward's U differs: the trace would be wrong with the task's gains
    u_task = formation_potential(p, record.estimate_position, config.circumradius,
                                 config.formation_side, config.center_gain, config.agent_gain)
    assert np.abs(u - u_task).max() > 1e-3 * np.abs(u).max()


@pytest.mark.slow
def test_quick_reproduction_writes_tables_and_figures(tmp_path):
    """The reproduction job (``fleet-env reproduce``) end to end on shortened episodes (a fast
    leader), as a subprocess; every file it announces exists."""
    out = subprocess.run([sys.executable, "-m", "baselines.evaluation.reports.reproduction", "--quick",
                          "--seeds", "2", "--no-progress", "--out", str(tmp_path),
                          "--set", "hold_time=3.0", "--set", "tail_time=1.0",
                          "--set", "leader_speed=1.0"],
                         capture_output=True, text=True, timeout=600, check=True).stdout
    announced = [Path(line.strip()) for line in out.split("wrote:\n")[1].splitlines()]
    assert all(path.is_file() for path in announced) and len(announced) >= 8
    table = (tmp_path / "metrics.md").read_text()
    assert table.count("| S2 | 3 |") == 2 * 8            # 8 cells in each of the two tables
    for name in ("C1", "C1-FF", "C2", "C2-PD"):
        assert f"| {name} |" in table
    header = (tmp_path / "metrics.csv").read_text().splitlines()[0]
    assert "radius_rms_moving_mean" in header and "radius_rms_moving_ci95" in header
    for figure in ("fig4_6_fbl_known.png", "fig4_7_nn_unknown.png", "fig4_8_comparison.png",
                   "fig4_9_map_fbl.png", "fig4_10_map_nn.png", "fig_errors_unknown.png"):
        assert tmp_path / figure in announced
        assert (tmp_path / figure).stat().st_size > 10_000


def test_reproduction_rejects_overrides_of_the_cells_fields(tmp_path):
    with pytest.raises(ValueError, match="set by each cell"):
        run_reproduction(tmp_path, quick=True, config_overrides={"n_followers": 4})
    with pytest.raises(TypeError, match="unknown config field"):
        run_reproduction(tmp_path, quick=True, config_overrides={"no_such_field": 1})
    assert not any(tmp_path.iterdir())                     # nothing ran, nothing written
