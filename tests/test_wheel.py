"""The wheel works from anywhere: build it, install it in a fresh venv, run the demo elsewhere.

``python -m build`` (without isolation: this environment's setuptools, no download) makes
the sdist and, from the sdist, the wheel, out of a copy of the source tree. A new venv gets
the wheel alone (``--no-deps``); its dependencies (numba, numpy, ...) come from this test's
environment through a ``.pth`` file placed after the venv's own site-packages, so the package
itself can only be the wheel's. Then ``fleet-env demo --quick`` runs in an empty folder with
no ``PYTHONPATH`` and must write its outputs there.
"""

from __future__ import annotations

import os
import shutil
import site
import subprocess
import sys
import venv
from pathlib import Path

import pytest

import fleet_env

ROOT = Path(__file__).resolve().parents[1]
# not part of a clean clone: left out of the copy that is built
IGNORED = shutil.ignore_patterns(".git", ".venv", "out", "runs", "build", "dist", "*.egg-info",
                                 "__pycache__", "*.pyc", "*.nbi", "*.nbc", ".pytest_cache",
                                 ".hypothesis")


def _run(command: list[str], **kwargs) -> subprocess.CompletedProcess:
    result = subprocess.run(command, capture_output=True, text=True, timeout=900, **kwargs)
    assert result.returncode == 0, f"{command} failed:\n{result.stdout}\n{result.stderr}"
    return result


@pytest.fixture(scope="module")
def dist(tmp_path_factory) -> Path:
    """The sdist and wheel of a copy of the source tree."""
    work = tmp_path_factory.mktemp("build")
    shutil.copytree(ROOT, work / "src", ignore=IGNORED)
    result = _run([sys.executable, "-m", "build", "--no-isolation", "--outdir",
                   str(work / "dist"), str(work / "src")])
    warnings = [line for line in (result.stdout + result.stderr).splitlines()
                if "warning" in line.lower() and "byte-compiling is disabled" not in line]
    assert not warnings, "\n".join(warnings)
    return work / "dist"


def test_build_makes_an_sdist_and_a_wheel_with_the_package_data(dist):
    import tarfile
    import zipfile

    version = fleet_env.__version__
    wheel = dist / f"fleet_env-{version}-py3-none-any.whl"
    sdist = dist / f"fleet_env-{version}.tar.gz"
    assert sorted(p.name for p in dist.iterdir()) == sorted([sdist.name, wheel.name])
    names = set(zipfile.ZipFile(wheel).namelist())
    assert {"fleet_env/paths/victoria_park_path.csv", "fleet_env/datasets.py",
            "baselines/cli.py", f"fleet_env-{version}.dist-info/licenses/LICENSE"} <= names
    assert not any(n.startswith(("tests/", "benchmarks/")) for n in names)
    with tarfile.open(sdist) as tar:
        assert f"fleet_env-{version}/fleet_env/paths/victoria_park_path.csv" in tar.getnames()


@pytest.mark.slow
def test_the_wheel_runs_the_demo_outside_the_repository(dist, tmp_path):
    # nothing of this checkout on the path: no PYTHONPATH (the test run's own is ".")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    env.update(MPLBACKEND="Agg", SDL_VIDEODRIVER="dummy")
    env_dir = tmp_path / "venv"
    venv.EnvBuilder(with_pip=True).create(env_dir)
    python = env_dir / "bin" / "python"
    own = Path(_run([str(python), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
                    env=env).stdout.strip())
    wheel = next(dist.glob("*.whl"))
    _run([str(python), "-m", "pip", "install", "--no-deps", "--no-index", "--quiet", str(wheel)],
         env=env)
    # after the install: pip would otherwise take this environment's (editable) fleet-env
    # for the same version already installed and skip the wheel
    (own / "zz_test_dependencies.pth").write_text("\n".join(site.getsitepackages()) + "\n")

    empty = tmp_path / "elsewhere"
    empty.mkdir()
    probe = ("import fleet_env, baselines; from fleet_env.scenarios import victoria_park_samples;"
             "print(fleet_env.__file__); print(baselines.__file__); print(fleet_env.__version__);"
             "print(victoria_park_samples().shape[1])")
    lines = _run([str(python), "-c", probe], cwd=empty, env=env).stdout.split()
    assert Path(lines[0]).is_relative_to(own) and Path(lines[1]).is_relative_to(own), lines
    assert lines[2:] == [fleet_env.__version__, "3"]
    script = env_dir / "bin" / "fleet-env"
    version = _run([str(script), "--version"], cwd=empty, env=env).stdout
    assert version.strip() == f"fleet-env {fleet_env.__version__}"

    result = _run([str(script), "demo", "--quick", "--no-progress"], cwd=empty, env=env)
    out = empty / "out" / "demo"
    written = {Path(line.strip()) for line in result.stdout.splitlines()
               if line.startswith("  out/")}
    assert {p.name for p in written} >= {"metrics.md", "metrics.csv", "comparison.png",
                                         "pf_fbl_ff.gif"}
    for path in written:
        assert (empty / path).is_file() and (empty / path).stat().st_size > 0, path
    assert "200 steps" in (out / "metrics.md").read_text()
    assert sorted(p.name for p in empty.iterdir()) == ["out"]
