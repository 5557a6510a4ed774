"""The metric catalog: how every SPEC §7.3 metric is named, scaled and printed.

:data:`CATALOG` maps each key of :func:`baselines.evaluation.metrics.episode_values` to one
:class:`Metric` (label, unit, scale, decimals, window); every table and CSV of the project
(``evaluate``, ``reproduce``, ``demo``, the fleet benchmark) goes through :func:`format_cell`,
:func:`markdown_table` and :func:`write_metrics_csv` here, so a metric reads the same
everywhere.
"""

from __future__ import annotations

import csv
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from baselines.evaluation.metrics import EVENT_NAMES, Interval
from fleet_env.recording import WINDOWS


@dataclass(frozen=True, kw_only=True)
class Metric:
    """How one metric is shown.

    ``label`` (e.g. ``"e_c mov"``) and ``unit`` (the shown unit, ``""`` for none) make the
    column header; ``scale`` converts the stored SI value to ``unit``; ``decimals`` is a
    digit count or a format spec such as ``".1e"``; ``window`` the SPEC §7.3 window it is
    computed over (:meth:`fleet_env.recording.EpisodeRecord.window`); ``missing`` the cell
    text when no episode had a finite value (``{total}``: the number of episodes).
    """

    key: str
    label: str
    unit: str = ""
    scale: float = 1.0
    decimals: int | str = 2
    window: str = "all"
    missing: str = "–"

    def __post_init__(self) -> None:
        if self.window not in WINDOWS:
            raise ValueError(f"Metric {self.key!r}: window must be one of {WINDOWS}, got "
                             f"{self.window!r}")

    @property
    def header(self) -> str:
        return f"{self.label} [{self.unit}]" if self.unit else self.label


_SHORT = {"hold": "hold", "moving": "mov", "tail": "tail"}


def _errors() -> list[Metric]:
    """Items 1-3: radius, spacing and shape RMS [mm] in each window."""
    out = []
    for name, symbol in (("radius", "e_c"), ("spacing", "e_s"), ("shape", "E_shape")):
        for window, short in _SHORT.items():
            out.append(Metric(key=f"{name}_rms_{window}", label=f"{symbol} {short}", unit="mm",
                              scale=1e3, decimals=1 if window == "hold" else 2, window=window))
    return out


def _fleet() -> list[Metric]:
    """Fleet management: formation error over the live followers per window [mm], the
    reconfiguration time and collisions after the events (all, and per kind), the mean
    message age."""
    out = [Metric(key=f"formation_rms_{window}", label=f"E_f {short}", unit="mm", scale=1e3,
                  decimals=1 if window == "hold" else 2, window=window)
           for window, short in _SHORT.items()]
    for suffix, name in [("", "")] + [(f"_{n}", f" {n}") for n in EVENT_NAMES.values()]:
        out.append(Metric(key=f"reconfiguration_time{suffix}", label=f"t_r{name}", unit="s",
                          decimals=1, missing="never (0/{total} settled)"))
        out.append(Metric(key=f"reconfiguration_collisions{suffix}",
                          label=f"collisions in t_r{name}", decimals=1))
    out.append(Metric(key="broadcast_age_mean", label="message age", unit="s"))
    return out


#: The keys only a fleet-managed record has (:func:`~baselines.evaluation.metrics.fleet_metrics`).
FLEET_KEYS: tuple[str, ...] = tuple(m.key for m in _fleet())

CATALOG: dict[str, Metric] = {m.key: m for m in _errors() + _fleet() + [
    Metric(key="settling_time", label="t_s", unit="s", decimals=1, window="hold",
           missing=">hold (0/{total} settled)"),
    Metric(key="phase_drift", label="phase drift", unit="rad/min", decimals=3,
           window="moving"),
    Metric(key="min_distance_ff", label="d_min FF", unit="m"),
    Metric(key="min_distance_fl", label="d_min FL", unit="m"),
    Metric(key="unsafe_fraction", label="unsafe", unit="%", scale=100.0, decimals=1),
    Metric(key="collision_steps", label="collisions", decimals=1),
    Metric(key="effort", label="J_τ"),
    Metric(key="peak_torque", label="peak ‖τ‖", unit="N m"),
    Metric(key="torque_variation", label="TV(τ)", unit="N m/s"),
    Metric(key="saturation", label="sat.", unit="%", scale=100.0, decimals=1),
    Metric(key="lyapunov_rise_hold", label="max ΔṼ hold", unit="J", decimals=".1e",
           window="hold"),
    Metric(key="lyapunov_rise_hold_after_start", label="max ΔṼ hold, k ≥ 1", unit="J",
           decimals=".1e", window="hold"),
    Metric(key="w_rise", label="max ΔW, t < T_end", unit="J", decimals=".1e"),
    Metric(key="nn_tracking_rms_moving", label="NN trk", unit="mm", scale=1e3,
           window="moving"),
    Metric(key="filtered_error_rms", label="‖r_ν‖ RMS", decimals=3),
    Metric(key="max_output_weight_norm", label="max ‖W‖_F"),
    Metric(key="max_hidden_weight_norm", label="max ‖V‖_F"),
    Metric(key="return", label="return", decimals=0),
]}


def metric(key: str) -> Metric:
    """The catalog entry of ``key``."""
    try:
        return CATALOG[key]
    except KeyError:
        raise ValueError(f"no metric {key!r} in the catalog; known: {sorted(CATALOG)}") from None


# ---------------------------------------------------------------------- cells
def format_interval(interval: Interval | None, scale: float = 1.0, decimals: int | str = 2,
                    missing: str = "–") -> str:
    """``mean ± half-width`` for a table cell, both times ``scale``; ``(k/B)`` when only k
    of B values were finite; ``missing`` (``{total}`` filled in) when none was."""
    if interval is None:
        return "–"
    if interval.count == 0:
        return missing.format(total=interval.total)
    spec = decimals if isinstance(decimals, str) else f".{decimals}f"
    text = f"{interval.mean * scale:{spec}}"
    if np.isfinite(interval.half_width):
        text += f" ± {interval.half_width * scale:{spec}}"
    if interval.count < interval.total:
        text += f" ({interval.count}/{interval.total})"
    return text


def format_cell(key: str, interval: Interval | None) -> str:
    """The table cell of metric ``key`` as the catalog says."""
    m = metric(key)
    return format_interval(interval, m.scale, m.decimals, m.missing)


def headers(keys: Sequence[str]) -> list[str]:
    return [metric(k).header for k in keys]


def metric_cells(summary: Mapping[str, Interval], keys: Sequence[str], failure: str = ""
                 ) -> list[str]:
    """The cells of ``keys``; a failed cell says why in its first column (``diverged``, the
    failure text before its parenthesis)."""
    if failure:
        return [failure.partition(" (")[0] or "failed"] + [""] * (len(keys) - 1)
    return [format_cell(k, summary.get(k)) for k in keys]


def markdown_table(header: Sequence[str], rows: Iterable[Sequence[str]]) -> str:
    """A GitHub markdown table (ending in a newline)."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------- CSV
def _interval_fields(interval: Interval | None, paired: bool) -> list[Any]:
    if interval is None:
        return ["", ""] if paired else ["", "", 0]
    out: list[Any] = [f"{interval.mean:.6g}", f"{interval.half_width:.3g}"]
    return out if paired else out + [interval.count]


def write_metrics_csv(path: str | Path, labels: Sequence[Mapping[str, Any]],
                      summaries: Sequence[Mapping[str, Interval]],
                      paired: Sequence[Mapping[str, Interval | None]] | None = None) -> Path:
    """One row per cell: its ``labels`` columns, then per metric (sorted keys) the mean, the
    95 % half-width and the finite count (SI units) and, with ``paired``, the paired
    difference to the reference (mean, half-width)."""
    if len(labels) != len(summaries) or (paired is not None and len(paired) != len(labels)):
        raise ValueError("labels, summaries and paired need one entry per row")
    path = Path(path)
    keys = sorted({k for s in summaries for k in s})
    parts = ("mean", "ci95", "count") + (("paired_mean", "paired_ci95") if paired else ())
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(list(labels[0]) + [f"{k}_{p}" for k in keys for p in parts]
                        if labels else [])
        for row, (label, summary) in enumerate(zip(labels, summaries)):
            cells = list(label.values())
            for key in keys:
                cells += _interval_fields(summary.get(key), paired=False)
                if paired is not None:
                    cells += _interval_fields(paired[row].get(key), paired=True)
            writer.writerow(cells)
    return path
