"""The data sets the project reads: a registry of their files, where to find them, a fetcher.

Each file of a data set is listed with the public URL it was copied from, its size and its
SHA-256. A data set is looked for, in this order:

1. ``$FLEET_ENV_DATA_DIR/<name>`` when that variable is set (then the only place looked at,
   and where :func:`fetch` downloads to);
2. ``../shared/data/<name>`` beside the repository, in a source checkout;
3. the user cache (``platformdirs.user_cache_path("fleet-env") / "data"``), where
   :func:`fetch` downloads with ``pooch``, checking every file's hash.

``$FLEET_ENV_DATA_URL`` (or ``fetch(base_url=...)``) names a mirror laid out as
``<url>/<name>/<file>`` to download from instead of the original sources.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import quote

__all__ = ["DATASETS", "DATA_DIR_ENV", "DATA_URL_ENV", "DataFile", "Dataset",
           "DatasetNotFoundError", "cache_dir", "dataset_dir", "fetch", "find", "get",
           "search_path", "shared_data_dir"]

DATA_DIR_ENV = "FLEET_ENV_DATA_DIR"
DATA_URL_ENV = "FLEET_ENV_DATA_URL"
_REPO_ROOT = Path(__file__).resolve().parent.parent


class DatasetNotFoundError(FileNotFoundError):
    """A data set is in none of the places looked at and was not (or could not be) fetched."""


@dataclass(frozen=True)
class DataFile:
    """One file of a data set: its path in the data set's folder and where it came from."""

    path: str     # relative, with "/" separators
    url: str      # the public original
    size: int     # [bytes]
    sha256: str


@dataclass(frozen=True)
class Dataset:
    """A named data set: its files and a one-line description with its citation."""

    name: str
    summary: str
    files: tuple[DataFile, ...]

    @property
    def size(self) -> int:
        """Total size of the files [bytes]."""
        return sum(f.size for f in self.files)

    def missing(self, folder: Path) -> list[str]:
        """The files absent from ``folder`` or of another size than registered."""
        return [f.path for f in self.files
                if not (folder / f.path).is_file() or (folder / f.path).stat().st_size != f.size]


def _github(repo: str, commit: str, path: str) -> str:
    """The download URL of ``path`` in GitHub repository ``repo`` at ``commit``."""
    return f"https://raw.githubusercontent.com/{repo}/{commit}/{quote(path)}"


_EKF_2D = ("tzuyichiu/EKF-SLAM-2D", "0a00b3d7a9255eea38a34d6007387c3ce5d69dff")
_EL2320 = ("ningwak/EL2320_project", "f560512c7c0b11f506994696e887604dfb09b8df")
_RFS = ("kykleung/RFS-SLAM", "aa5170be675391642c7ecfe6c7a3d39d218e674d")
_ZAMORA = ("ezamorag/EKFSLAM_for_Victoria_Park_Benchmark",
           "18bf9df527d996825b3646e3294f495c1381259a")

#: Every data set, by name. Sizes and hashes are those of the copies in ../shared/data (their
#: git blob ids equal the source repositories' blobs at the commits named).
DATASETS: dict[str, Dataset] = {d.name: d for d in (
    Dataset("victoria_park",
            "ACFR Victoria Park run (Guivant & Nebot, IEEE T-RA 17(3), 2001): odometry, GPS "
            "and tree detections of a truck's 26-minute drive",
            (DataFile("aa3_dr.mat", _github(*_EKF_2D, "aa3_dr.mat"), 1239216,
                      "6ce2c4f757023b7d275cc14f24ff2ffcca21ea68cfa360bc854e620a706eb358"),
             DataFile("aa3_gpsx.mat", _github(*_EKF_2D, "aa3_gpsx.mat"), 89624,
                      "521fc4c6e0ea3851ffb463c3d9c0578044e9178c4fb87f37c703bb587f38c755"),
             DataFile("info.txt", _github(*_EKF_2D, "info.txt"), 1624,
                      "f802e074e3697b2a2f22addd0b6b227fd4b21b12a11aa111425b2b0d807b50e2"),
             DataFile("car.bmp",
                      _github(*_EL2320, "dataVictoriaPark/victoria_park (original data)/car.bmp"),
                      391834,
                      "c1db2ae3efee3ffaee0af8a835a3d42982471b8a075f6044d460feb45a53a98e"),
             DataFile("derived/measurements.dat",
                      _github(*_RFS, "data/VictoriaPark/measurements.dat"), 2330856,
                      "b0737e2d312cbb80d466a8f1d6048e11dd06939a5ffb63becc8b954cde149746"),
             DataFile("derived/VictoriaParkSinSincronizar.mat",
                      _github(*_ZAMORA, "VictoriaParkSinSincronizar.mat"), 1643042,
                      "8e5212b3028d40f64dcf7b43f68f89e67ea4b0c0b3ec01835997381fe9d96997"))),
)}


def get(name: str) -> Dataset:
    """The registered data set ``name``; ``ValueError`` naming the known ones otherwise."""
    if not isinstance(name, str) or name not in DATASETS:
        raise ValueError(f"unknown data set {name!r}; data sets are {sorted(DATASETS)}")
    return DATASETS[name]


def cache_dir() -> Path:
    """The user cache of downloaded data sets (it may not exist yet)."""
    from platformdirs import user_cache_path
    return user_cache_path("fleet-env") / "data"


def shared_data_dir() -> Path | None:
    """``../shared/data`` beside the repository in a source checkout, else None."""
    if not (_REPO_ROOT / "pyproject.toml").is_file():
        return None
    return _REPO_ROOT.parent / "shared" / "data"


def search_path() -> list[Path]:
    """The folders holding data sets, in the order they are looked at."""
    override = os.environ.get(DATA_DIR_ENV)
    if override:
        return [Path(override).expanduser()]
    shared = shared_data_dir()
    return ([shared] if shared is not None and shared.is_dir() else []) + [cache_dir()]


def find(name: str) -> Path | None:
    """The first folder of :func:`search_path` that holds every file of ``name``, or None."""
    dataset = get(name)
    for root in search_path():
        if not dataset.missing(root / name):
            return root / name
    return None


def _target(name: str) -> Path:
    """Where :func:`fetch` downloads ``name``: the last folder of the search path."""
    return search_path()[-1] / name


def _not_found(dataset: Dataset, reason: str, url: str) -> DatasetNotFoundError:
    return DatasetNotFoundError(
        f"data set {dataset.name!r} {reason}; `fleet-env data fetch {dataset.name}` "
        f"(fleet_env.datasets.fetch) downloads it from {url} and the other sources of "
        f"fleet_env.datasets.DATASETS[{dataset.name!r}] into {_target(dataset.name)} (or from "
        f"a mirror: {DATA_URL_ENV}); or set {DATA_DIR_ENV} to a folder holding "
        f"{dataset.name}/")


def dataset_dir(name: str, *, download: bool = False) -> Path:
    """The folder of data set ``name``; with ``download``, :func:`fetch` it when absent.

    Raises :class:`DatasetNotFoundError` naming the data set, its source, the cache and
    ``FLEET_ENV_DATA_DIR`` when it is found nowhere (and ``download`` is false).
    """
    found = find(name)
    if found is not None:
        return found
    if download:
        return fetch(name)
    dataset = get(name)
    looked = ", ".join(str(root / name) for root in search_path())
    raise _not_found(dataset, f"is not in {looked}", dataset.files[0].url)


def fetch(name: str, *, base_url: str | None = None, progress: bool = False) -> Path:
    """Download data set ``name`` into the last folder of :func:`search_path` unless an
    earlier one holds it; return its folder.

    Files already there are kept if their SHA-256 matches the registry's and downloaded
    again otherwise.

    Parameters
    ----------
    name : a key of :data:`DATASETS`.
    base_url : a mirror laid out as ``<base_url>/<name>/<file>``; default
        ``$FLEET_ENV_DATA_URL``, else each file's public source.
    progress : show a progress bar per file.

    Raises
    ------
    DatasetNotFoundError
        A file could not be downloaded (no network, unreachable mirror): names the data set,
        the URL, the target folder and ``FLEET_ENV_DATA_DIR``.
    ValueError
        A downloaded file's SHA-256 differs from the registry's (the file is named; nothing
        corrupted is kept).
    """
    dataset = get(name)
    *earlier, last = search_path()
    for root in earlier:
        if not dataset.missing(root / name):
            return root / name
    import pooch
    import requests

    base_url = base_url or os.environ.get(DATA_URL_ENV) or None
    target = last / name
    for f in dataset.files:
        url = (f"{base_url.rstrip('/')}/{quote(name)}/{quote(f.path)}" if base_url
               else f.url)
        local = target / f.path
        try:
            pooch.retrieve(url, known_hash=f"sha256:{f.sha256}", fname=local.name,
                           path=local.parent, progressbar=progress)
        except (requests.RequestException, OSError) as error:
            raise _not_found(dataset, f"could not be downloaded: {f.path} from {url} "
                                      f"failed ({error})", url) from error
        except ValueError as error:
            raise ValueError(f"data set {name!r}: file {f.path} downloaded from {url} is "
                             f"corrupted ({error})") from error
    return target
