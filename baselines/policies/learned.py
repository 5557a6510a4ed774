"""Trained Stable-Baselines3 policies on disk, and back as :class:`~baselines.policies.protocol.Policy`.

A *policy bundle* is a folder holding everything needed to act the way the model acted in
training:

* ``model.zip``: the SB3 model (``PPO``/``SAC`` ``save``);
* ``vecnormalize.pkl``: the observation statistics of the training run's ``VecNormalize``
  (optional: models trained without observation normalisation have none);
* ``policy.json``: the algorithm, the view (``"shared"``: one follower's observation in, its two
  torques out, every follower running the same network; ``"centralized"``: the
  ``fleet_env/LeaderFollower-v0`` view), the action scale (the torque limit for actions
  rescaled to [-1, 1]), the observation size and frame (:mod:`baselines.policies.features`: ``"body"``
  if the model was trained on body-frame observations), and under ``"env"`` the
  :class:`~fleet_env.config.FleetConfig` settings it was trained for (the fields that differ
  from the defaults, e.g. ``action_mode``; :func:`env_settings`), from which
  :func:`bundle_config` rebuilds the env's configuration.

:func:`load_policy` turns a bundle into a :class:`~baselines.policies.predict.ModelPolicy` for any fleet env
of the same observation size, e.g. for :func:`baselines.evaluate`. :func:`load_model` does
the same for a plain SB3 ``.zip`` saved outside a bundle (no normalisation statistics, no
``policy.json``: what it can tell is read off the model's spaces).
"""

from __future__ import annotations

import json
import pickle
import zipfile
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from baselines.policies.features import FRAMES, FeatureMap
from baselines.policies.predict import ModelPolicy
from baselines.policies.protocol import EnvSpec
from fleet_env.config import NESTED_KEYWORDS, FleetConfig, make_config

MODEL_FILE = "model.zip"
NORMALIZER_FILE = "vecnormalize.pkl"
METADATA_FILE = "policy.json"
VIEWS = ("shared", "centralized")
ALGORITHMS = ("ppo", "sac")


@dataclass(frozen=True)
class BundleInfo:
    """What ``policy.json`` records about a trained policy."""

    algorithm: str
    view: str
    action_scale: float
    observation_size: int
    n_followers: int
    observation_frame: str = "world"
    env: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.algorithm not in ALGORITHMS:
            raise ValueError(f"algorithm must be one of {ALGORITHMS}, got {self.algorithm!r}")
        if self.view not in VIEWS:
            raise ValueError(f"view must be one of {VIEWS}, got {self.view!r}")
        if self.observation_frame not in FRAMES:
            raise ValueError(f"observation_frame must be one of {FRAMES}, got "
                             f"{self.observation_frame!r}")
        if not self.action_scale > 0:
            raise ValueError(f"action_scale must be > 0, got {self.action_scale!r}")


def _plain(value: Any) -> Any:
    """``value`` as JSON (tuples as lists), or raise ``TypeError`` for what JSON cannot hold."""
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    if isinstance(value, (tuple, list)):
        return [_plain(v) for v in value]
    raise TypeError(f"not a plain value: {type(value).__name__}")


def env_settings(config: FleetConfig) -> dict[str, Any]:
    """The settings of ``config`` that differ from the default :class:`FleetConfig`, as
    JSON-able keyword arguments of :func:`fleet_env.make_config` (nested blocks by their flat
    keywords, e.g. ``center_gain``; a derived ``observation_position_limit`` is left out).
    ``ValueError`` names a setting that has no plain form (e.g. a changed ``slam`` block)."""
    default = FleetConfig()
    settings: dict[str, Any] = {}
    for f in fields(FleetConfig):
        value, standard = getattr(config, f.name), getattr(default, f.name)
        if f.name == "observation_position_limit" and value == config.derived_position_limit:
            continue
        if value == standard:
            continue
        flat = [k for k, block in NESTED_KEYWORDS.items() if block == f.name]
        try:
            if flat:
                settings.update({k: _plain(getattr(value, k)) for k in flat
                                 if getattr(value, k) != getattr(standard, k)})
            else:
                settings[f.name] = _plain(value)
        except TypeError:
            raise ValueError(f"the env setting {f.name!r} cannot be recorded in policy.json "
                             f"(only plain values and the flat keywords of "
                             f"{sorted(set(NESTED_KEYWORDS.values()))} can)") from None
    return settings


def bundle_config(directory: str | Path, **overrides: Any) -> FleetConfig:
    """The :class:`FleetConfig` a bundle was trained for (its ``policy.json`` ``"env"``),
    with ``overrides`` (e.g. ``scenario``) on top; ``fleet_env.parallel_env(config=...)``
    rebuilds its env."""
    return make_config(**{**read_info(directory).env, **overrides})


def save_bundle(directory: str | Path, model: Any, info: BundleInfo,
                normalizer: Any | None = None) -> Path:
    """Write ``model`` (an SB3 model), ``normalizer`` (a ``VecNormalize`` or None) and
    ``info`` into ``directory``; returns the folder."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    # where this machine kept its TensorBoard logs is no part of the policy
    model.save(directory / MODEL_FILE, exclude=["tensorboard_log"])
    normalizer_path = directory / NORMALIZER_FILE
    if normalizer is not None:
        normalizer.save(normalizer_path)
    elif normalizer_path.exists():
        normalizer_path.unlink()   # never pair a model with another run's statistics
    (directory / METADATA_FILE).write_text(json.dumps(asdict(info), indent=2) + "\n")
    return directory


def read_info(directory: str | Path) -> BundleInfo:
    """The :class:`BundleInfo` of a bundle folder."""
    path = Path(directory) / METADATA_FILE
    if not path.is_file():
        raise FileNotFoundError(f"{path} not found: not a policy bundle (see "
                                f"baselines.policies.learned.save_bundle)")
    return BundleInfo(**json.loads(path.read_text()))


def _algorithm_class(name: str):
    import stable_baselines3  # lazy: the 'rl' extra

    return {"ppo": stable_baselines3.PPO, "sac": stable_baselines3.SAC}[name]


def load_policy(directory: str | Path, env: Any, name: str | None = None) -> ModelPolicy:
    """A bundle as a deterministic :class:`~baselines.policies.predict.ModelPolicy` for ``env`` (a fleet
    env or a :class:`~fleet_env.config.FleetConfig`); ``ValueError`` if the env's
    observations, fleet size or action mode do not fit the model."""
    directory = Path(directory)
    info = read_info(directory)
    spec = EnvSpec.from_env(env)
    trained_mode = info.env.get("action_mode", "torque")
    if spec.action_mode != trained_mode:
        raise ValueError(f"{directory}: the model was trained with action_mode="
                         f"{trained_mode!r}, the env has {spec.action_mode!r} (rebuild it with "
                         f"baselines.policies.learned.bundle_config)")
    if spec.layout.size != info.observation_size:
        raise ValueError(f"{directory}: the model expects follower observations of size "
                         f"{info.observation_size}, the env gives {spec.layout.size} "
                         f"(n_neighbors differs)")
    if info.view == "centralized" and len(spec.agents) != info.n_followers:
        raise ValueError(f"{directory}: a centralized model for {info.n_followers} followers "
                         f"cannot drive {len(spec.agents)}")
    model = _algorithm_class(info.algorithm).load(directory / MODEL_FILE, device="cpu")
    return ModelPolicy(model, spec, name=name or f"{info.algorithm}_{info.view}",
                       centralized=info.view == "centralized",
                       preprocess=Preprocess(FeatureMap(info.observation_frame, spec.layout),
                                             _load_normalizer(directory / NORMALIZER_FILE)),
                       action_scale=info.action_scale)


def _load_normalizer(path: Path) -> Any | None:
    if not path.is_file():
        return None
    # what VecNormalize.load does, without a VecEnv to attach: normalize_obs only uses the
    # statistics (obs_rms, clip_obs, epsilon)
    with path.open("rb") as handle:
        normalizer = pickle.load(handle)
    normalizer.training = False
    return normalizer


class Preprocess:
    """Observations as the model saw them in training: the feature map, then the
    ``VecNormalize`` statistics (if any)."""

    def __init__(self, features: FeatureMap, normalizer: Any | None) -> None:
        self.features = features
        self.normalizer = normalizer

    def __call__(self, observations: np.ndarray) -> np.ndarray:
        obs = self.features(observations)
        return obs if self.normalizer is None else self.normalizer.normalize_obs(obs)


def model_algorithm(path: str | Path) -> str:
    """``"ppo"`` or ``"sac"``: the algorithm of an SB3 model ``.zip``, from the policy class
    its ``data`` entry names (read as JSON; nothing is unpickled). ``ValueError`` if the
    file is not an SB3 model of either."""
    path = Path(path)
    try:
        with zipfile.ZipFile(path) as archive:
            data = json.loads(archive.read("data"))
        module = str(data["policy_class"]["__module__"])
    except (OSError, KeyError, TypeError, ValueError, zipfile.BadZipFile) as error:
        raise ValueError(f"{path}: not a Stable-Baselines3 model .zip ({error})") from None
    if module.startswith("stable_baselines3.sac"):
        return "sac"
    if module.startswith("stable_baselines3.common.policies"):
        return "ppo"
    raise ValueError(f"{path}: a model of policy module {module!r}; only PPO and SAC models "
                     f"load (or save a policy bundle, see save_bundle)")


def load_model(path: str | Path, env: Any, name: str | None = None) -> ModelPolicy:
    """A plain SB3 PPO/SAC model ``.zip`` as a deterministic
    :class:`~baselines.policies.predict.ModelPolicy` for ``env`` (a fleet env or a
    :class:`~fleet_env.config.FleetConfig`).

    The model sees the env's observations as they are (world frame, no ``VecNormalize``:
    train through :func:`baselines.training.stable_baselines.train` and load its bundle for
    those). Its view follows from its observation size: one follower's (shared policy) or
    the fleet's concatenation (centralized); its actions are scaled so that the bound of its
    action space is the torque limit (1 for a model of ``sb3_vec_env``'s torques, the torque
    limit for actions in [-1, 1]). ``ValueError`` if the sizes fit neither view.
    """
    path = Path(path)
    algorithm = model_algorithm(path)
    model = _algorithm_class(algorithm).load(path, device="cpu")
    spec = EnvSpec.from_env(env)
    size, n = int(np.prod(model.observation_space.shape)), len(spec.agents)
    if size not in (spec.layout.size, n * spec.layout.size):
        raise ValueError(f"{path}: the model expects observations of size {size}, the env "
                         f"gives {spec.layout.size} per follower ({n} followers, "
                         f"{n * spec.layout.size} for the fleet)")
    centralized = size != spec.layout.size
    actions = 2 * (n if centralized else 1)
    if int(np.prod(model.action_space.shape)) != actions:
        raise ValueError(f"{path}: the model gives {int(np.prod(model.action_space.shape))} "
                         f"actions, the env needs {actions}")
    bound = float(np.max(np.abs(model.action_space.high)))
    if not (np.isfinite(bound) and bound > 0):
        raise ValueError(f"{path}: the model's action space has no finite bound ({bound})")
    return ModelPolicy(model, spec, name=name or f"{algorithm}_{path.stem}",
                       centralized=centralized, action_scale=spec.torque_limit / bound)
