"""Victoria Park: loader conventions (fast) and the whole EKF-SLAM run against GPS (slow).

Skipped with a reason when the data set is found nowhere (``fleet_env.datasets.find``).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from fleet_env.datasets import dataset_dir
from fleet_env.slam.victoria_park import (
    VP_CAR,
    VictoriaParkConfig,
    gps_spikes,
    initial_heading_from_gps,
    load_victoria_park,
    run_victoria_park,
    score_against_gps,
)


@pytest.fixture(scope="module")
def data():
    try:
        dataset_dir("victoria_park")
    except FileNotFoundError as exc:
        pytest.skip(f"Victoria Park data set not available: {exc}")
    return load_victoria_park()


def test_loader_shapes_and_bearing_convention(data) -> None:
    assert data.odometry.shape == (61945, 2) and data.odo_time.shape == (61945,)
    assert len(data.scans) == data.scan_time.size == 7249
    z = np.concatenate(data.scans)
    assert z.shape == (52974, 3)
    # converted from the scanner's 0…π (π/2 ahead) to ours: 0 ahead, + left, within ±90°
    assert np.all(np.abs(z[:, 1]) <= math.pi / 2 + 1e-9)
    assert 1.4 < z[:, 0].min() and z[:, 0].max() < 80.0
    assert np.all(np.diff(data.odo_time) > 0) and np.all(np.diff(data.scan_time) > 0)
    assert data.gps.shape == (4466, 2)
    assert VP_CAR.laser_forward == pytest.approx(3.78) and VP_CAR.encoder_offset == pytest.approx(0.76)


def test_gps_spike_rule_flags_the_known_jumps(data) -> None:
    spikes = gps_spikes(data.gps_time, data.gps)
    assert spikes.sum() == 4
    assert np.any(spikes & (data.gps[:, 0] < -250))  # the 141 m jump at t = 1244 s


def test_initial_heading_from_the_first_metres(data) -> None:
    heading = math.degrees(initial_heading_from_gps(data))
    assert 35.5 < heading < 37.5  # the literature uses 36°


def test_dead_reckoning_drifts_by_about_150_m(data) -> None:
    dr = run_victoria_park(data, VictoriaParkConfig(initial_heading=math.radians(36.0)), use_laser=False)
    rms = score_against_gps(dr, data).rms
    assert 100.0 < rms < 200.0
    assert dr.landmarks.shape == (0, 2)


@pytest.mark.slow
def test_whole_run_against_gps(data) -> None:
    """The whole 26-minute run beats the public Octave EKF-SLAM (3.24 m RMS, final loop not closed).

    Bounds: RMS < 3 m overall (the target) and < 3 m over the final loop after t = 1375 s, where the
    reference drifts to 8–10 m; max < 15 m (one lone GPS fix between two outages is 11–12 m off);
    300–900 trees: the park has a few hundred trunks in range of the path, and a map with many
    more would mean the associations failed and trees were duplicated.
    """
    run = run_victoria_park(data)
    score = score_against_gps(run, data)
    assert np.all(np.isfinite(run.poses)) and np.all(np.isfinite(run.landmarks))
    assert score.rms < 3.0
    assert score.rms_between(start=1375.0) < 3.0
    assert score.max < 15.0
    assert 300 <= run.landmarks.shape[0] <= 900
    # the victoria_park scenario's packaged leader path is this run, sampled at 1 Hz
    # (written by `benchmarks/victoria_park.py --leader-path`)
    from fleet_env.scenarios import victoria_park_samples
    path = victoria_park_samples()
    t = run.times - run.times[0]
    for k in (1, 2):
        np.testing.assert_allclose(path[:, k], np.interp(path[:, 0], t, run.poses[:, k - 1]),
                                   atol=0.05)
    assert run.n_scans > 7000
