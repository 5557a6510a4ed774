"""The leader's results page (benchmarks/leader_results.py): its quick mode writes every row
with finite numbers, and the leader leaves its plan only when it steers on its estimate."""

import math
import re

import numpy as np

from benchmarks import leader_results

NUMBER = re.compile(r"^(-?\d+(?:\.\d+)?) ± (\d+(?:\.\d+)?)$")


def table_rows(text: str) -> list[list[str]]:
    """The cells of the results table's data rows (the first table of the page)."""
    start = text.index("| path | leader_navigation |")
    lines = text[start:].split("\n\n")[0].splitlines()[2:]
    return [[cell.strip() for cell in line.strip("|").split("|")] for line in lines]


def test_quick_page_has_every_row_with_finite_numbers(tmp_path, capsys):
    out = tmp_path / "leader.md"
    assert leader_results.main(["--quick", "--seeds", "2", "--output", str(out)]) == 0
    assert f"wrote:\n  {out}" in capsys.readouterr().out
    text = out.read_text()
    rows = table_rows(text)
    expected = [(p, n, c) for p in ("random", "thesis_s1", "thesis_s2")
                for n in ("truth", "estimate") for c in ("C1-FF", "C2")]
    assert [tuple(r[:3]) for r in rows] == expected
    for row in rows:
        values = [NUMBER.match(cell) for cell in row[3:-1]]
        assert all(values), row                       # "mean ± std" over both seeds, no "(k/B)"
        means = [float(m.group(1)) for m in values]
        assert all(math.isfinite(v) for v in means), row
        shape, radius, effort, _, dev_rms, dev_max, est_err = means
        assert 0 < radius and 0 < shape < 500 and effort > 0 and est_err > 0, row
        if row[1] == "truth":                         # the plan itself
            assert dev_rms == dev_max == 0.0, row
        else:                                         # the estimate moves the real leader
            assert 1.0 < dev_rms <= dev_max, row
        assert float(row[-1].split()[0]) >= 0
    assert "## Reactive leader and SLAM speed" in text
    for name, row in (("reactive_leader.md", "| zero torque |"),
                      ("slam_speed.md", "| `predict` per call, 15 landmarks |")):
        quoted = [line for line in (leader_results.RESULTS / name).read_text().splitlines()
                  if line.startswith(row)]
        assert len(quoted) == 1 and quoted[0] in text, name     # copied from the page
    assert "13 waypoints 1 m apart" in text and "0.70 1/m" in text


def test_leader_values_measure_the_deviation_from_the_plan():
    class Record:                                     # the two fields leader_values reads
        leader_positions = np.zeros((1, 5, 2))
        estimate_error = np.full((1, 5), 0.2)

        @staticmethod
        def window(name):
            assert name == "moving"
            return np.array([False, True, True, True, False])

    planned = np.zeros((1, 5, 2))
    planned[0, 1:4, 0] = [0.3, 0.0, 0.4]              # 3-4-5 : RMS over the moving steps
    values = leader_results.leader_values(Record(), planned)
    assert np.isclose(values["deviation_rms"][0], np.sqrt((0.09 + 0.16) / 3))
    assert values["deviation_max"][0] == 0.4
    assert np.isclose(values["estimate_error_rms"][0], 0.2)
