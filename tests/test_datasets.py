"""fleet_env.datasets: the registry against the local copy, the lookup order, and fetch()
through pooch from a local HTTP mirror of ``../shared/data`` (download, hash check, cache,
corruption, offline). Tests that need the copy skip with a reason when it is absent."""

from __future__ import annotations

import functools
import hashlib
import http.server
import re
import shutil
import socket
import threading
from pathlib import Path

import pytest

from baselines.cli import main
from fleet_env import datasets
from fleet_env.datasets import (
    DATA_DIR_ENV,
    DATA_URL_ENV,
    DATASETS,
    DatasetNotFoundError,
)

VP = DATASETS["victoria_park"]
SHARED = datasets.shared_data_dir()   # before any test hides it


def _shared_copy() -> Path:
    if SHARED is None or VP.missing(SHARED / VP.name):
        pytest.skip(f"no complete copy of {VP.name} in ../shared/data beside the repository "
                    f"({SHARED}): the registry and the mirror tests read it")
    return SHARED


class _Mirror:
    """A local HTTP server over a folder laid out as ``<name>/<file>``; counts requests."""

    def __init__(self, folder: Path) -> None:
        self.requests: list[str] = []
        mirror = self

        class Handler(http.server.SimpleHTTPRequestHandler):
            def log_message(self, *args) -> None:   # quiet
                mirror.requests.append(self.path)

        handler = functools.partial(Handler, directory=str(folder))
        self.server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
        self.url = f"http://127.0.0.1:{self.server.server_address[1]}"
        self.thread = threading.Thread(target=self.server.serve_forever, daemon=True)
        self.thread.start()

    def close(self) -> None:
        self.server.shutdown()
        self.server.server_close()


@pytest.fixture
def mirror():
    served = _Mirror(_shared_copy())
    yield served
    served.close()


@pytest.fixture
def cache(tmp_path, monkeypatch) -> Path:
    """No data directory variable, no shared copy: the user cache (XDG_CACHE_HOME) only."""
    monkeypatch.delenv(DATA_DIR_ENV, raising=False)
    monkeypatch.delenv(DATA_URL_ENV, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    monkeypatch.setattr(datasets, "shared_data_dir", lambda: None)
    return tmp_path / "xdg" / "fleet-env" / "data"


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _closed_port_url() -> str:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    return f"http://127.0.0.1:{port}"


# ---------------------------------------------------------------------- the registry
def test_registry_sizes_and_hashes_are_the_local_copy():
    folder = _shared_copy() / VP.name
    for f in VP.files:
        assert (folder / f.path).stat().st_size == f.size, f.path
        assert _sha256(folder / f.path) == f.sha256, f.path
    # every file of the copy is registered, except the team's own notes
    on_disk = {p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file()}
    assert on_disk - {f.path for f in VP.files} == {"README.md"}


def test_every_source_is_a_file_at_a_pinned_commit():
    for f in VP.files:
        assert re.fullmatch(r"https://raw\.githubusercontent\.com/[\w.-]+/[\w.-]+/[0-9a-f]{40}/"
                            r"\S+", f.url), f.url
        assert f.url.endswith(Path(f.path).name) and " " not in f.url


def test_unknown_data_set_is_named():
    with pytest.raises(ValueError, match=r"unknown data set 'nope'.*victoria_park"):
        datasets.fetch("nope")
    with pytest.raises(ValueError, match="unknown data set"):
        datasets.dataset_dir(3)


# ---------------------------------------------------------------------- lookup order
def test_the_variable_is_the_only_place_looked_at(tmp_path, monkeypatch):
    monkeypatch.setenv(DATA_DIR_ENV, str(tmp_path))
    assert datasets.search_path() == [tmp_path]
    with pytest.raises(DatasetNotFoundError) as error:
        datasets.dataset_dir(VP.name)
    message = str(error.value)
    for part in (repr(VP.name), str(tmp_path / VP.name), VP.files[0].url, DATA_DIR_ENV,
                 f"fleet-env data fetch {VP.name}"):
        assert part in message


def test_shared_copy_comes_before_the_cache(monkeypatch, tmp_path):
    shared = _shared_copy()
    monkeypatch.delenv(DATA_DIR_ENV, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert datasets.search_path() == [shared, tmp_path / "fleet-env" / "data"]
    assert datasets.find(VP.name) == shared / VP.name
    assert datasets.fetch(VP.name, base_url=_closed_port_url()) == shared / VP.name


def test_a_truncated_copy_does_not_count(cache, mirror):
    datasets.fetch(VP.name, base_url=mirror.url)
    small = cache / VP.name / "aa3_gpsx.mat"
    small.write_bytes(small.read_bytes()[:-1])
    assert VP.missing(cache / VP.name) == ["aa3_gpsx.mat"]
    with pytest.raises(DatasetNotFoundError, match=str(cache / VP.name)):
        datasets.dataset_dir(VP.name)


# ---------------------------------------------------------------------- fetch
def test_fetch_downloads_into_the_cache_checks_and_reuses(cache, mirror):
    folder = datasets.fetch(VP.name, base_url=mirror.url)
    assert folder == cache / VP.name == datasets.dataset_dir(VP.name)
    shared = _shared_copy() / VP.name
    for f in VP.files:
        assert (folder / f.path).read_bytes() == (shared / f.path).read_bytes(), f.path
    assert sorted(mirror.requests) == sorted(f"/{VP.name}/{f.path}" for f in VP.files)
    # a second fetch downloads nothing; a corrupted cached file (same size) is fetched again
    datasets.fetch(VP.name, base_url=mirror.url)
    assert len(mirror.requests) == len(VP.files)
    bad = folder / "derived" / "measurements.dat"
    bad.write_bytes(b"0" * bad.stat().st_size)
    datasets.fetch(VP.name, base_url=mirror.url)
    assert mirror.requests[len(VP.files):] == [f"/{VP.name}/derived/measurements.dat"]
    assert _sha256(bad) == VP.files[4].sha256 and VP.files[4].path == "derived/measurements.dat"


def test_load_victoria_park_downloads_when_allowed(cache, mirror, monkeypatch):
    from fleet_env.slam.victoria_park import load_victoria_park

    monkeypatch.setenv(DATA_URL_ENV, mirror.url)
    with pytest.raises(DatasetNotFoundError):
        load_victoria_park()
    assert not mirror.requests
    data = load_victoria_park(download=True)
    assert data.odometry.shape == (61945, 2) and len(data.scans) == 7249


def test_a_corrupted_download_is_refused_and_not_kept(cache, tmp_path):
    copy = tmp_path / "mirror"
    shutil.copytree(_shared_copy() / VP.name, copy / VP.name)
    bad = copy / VP.name / "derived" / "VictoriaParkSinSincronizar.mat"
    bad.chmod(0o644)
    data = bytearray(bad.read_bytes())
    data[1000] ^= 0xFF
    bad.write_bytes(bytes(data))
    served = _Mirror(copy)
    try:
        with pytest.raises(ValueError, match=r"derived/VictoriaParkSinSincronizar\.mat.*"
                                             r"corrupted.*hash"):
            datasets.fetch(VP.name, base_url=served.url)
    finally:
        served.close()
    assert not (cache / VP.name / "derived" / "VictoriaParkSinSincronizar.mat").exists()
    assert datasets.find(VP.name) is None


def test_offline_fetch_names_the_data_set_url_cache_and_variable(cache):
    url = _closed_port_url()
    with pytest.raises(DatasetNotFoundError) as error:
        datasets.fetch(VP.name, base_url=url)
    message = str(error.value)
    for part in (repr(VP.name), f"{url}/{VP.name}/aa3_dr.mat", str(cache / VP.name),
                 DATA_DIR_ENV, "could not be downloaded"):
        assert part in message


# ---------------------------------------------------------------------- fleet-env data
def test_cli_fetch_path_and_list(cache, mirror, capsys):
    assert main(["data", "list"]) == 0
    assert f"{VP.name}: 6 files, 5.7 MB, not found" in capsys.readouterr().out
    assert main(["data", "fetch", VP.name, "--mirror", mirror.url, "--no-progress"]) == 0
    assert capsys.readouterr().out.strip() == str(cache / VP.name)
    assert main(["data", "path", VP.name]) == 0
    assert capsys.readouterr().out.strip() == str(cache / VP.name)
    assert main(["data", "list"]) == 0
    assert f"{VP.name}: 6 files, 5.7 MB, {cache / VP.name}" in capsys.readouterr().out


def test_cli_errors_are_one_line(cache, capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["data", "path", VP.name])
    assert exit_.value.code == 2
    line = capsys.readouterr().err.strip().splitlines()[-1]
    assert line.startswith("fleet-env data: error: data set 'victoria_park' is not in")
    with pytest.raises(SystemExit) as exit_:
        main(["data", "fetch", VP.name, "--mirror", _closed_port_url(), "--no-progress"])
    assert exit_.value.code == 2
    assert "could not be downloaded" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exit_:
        main(["data", "fetch", "nope"])
    assert exit_.value.code == 2 and "invalid choice: 'nope'" in capsys.readouterr().err
