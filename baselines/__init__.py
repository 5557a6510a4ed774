"""baselines: the thesis's controllers as policies, and the application around the library.

>>> import fleet_env, baselines
>>> env = fleet_env.parallel_env(n_followers=3, scenario="thesis_s2")
>>> policy = baselines.make_policy("pf_fbl_ff", env)
>>> obs, infos = env.reset(seed=0); policy.reset(seed=0)
>>> obs, rewards, terms, truncs, infos = env.step(policy.act(obs))

``baselines.POLICIES`` lists the reference names: ``pf_fbl`` (C1), ``pf_fbl_ff`` (C1-FF),
``nn_adaptive`` (C2) and ``nn_pd`` (C2-PD); :func:`load_policy` turns a trained policy bundle
into a policy; :func:`evaluate` compares any policies paired over fixed seeds.

Where things live (one subpackage per role):

* :mod:`baselines.policies`: the policy protocol, the thesis's controllers, learned-policy
  adapters and bundles;
* :mod:`baselines.training`: Stable-Baselines3, RLlib and TorchRL training, the mixed-team
  env ``baselines/MixedTeam-v0`` (registered on import);
* :mod:`baselines.evaluation`: batched rollouts, metrics, :func:`evaluate` and the report jobs;
* :mod:`baselines.cli` and :mod:`baselines.jobs`: the ``fleet-env`` command, one thin
  dispatcher over the jobs; :mod:`baselines.data`: its ``data`` job.

Imports: :mod:`fleet_env` (never the other way round); never ``benchmarks`` at module level.
"""

from baselines.evaluation.harness import Evaluation, evaluate
from baselines.policies.learned import bundle_config, load_policy
from baselines.policies.neural_adaptive import NeuralAdaptivePolicy
from baselines.policies.potential_field import PotentialFieldPolicy
from baselines.policies.predict import ModelPolicy, PredictAdapter
from baselines.policies.protocol import BatchedPolicy, EnvSpec, Policy
from baselines.policies.registry import DESCRIPTIONS, POLICIES, make_policy
from baselines.training.mixed_team import MixedTeamEnv, register_envs

register_envs()

__all__ = ["BatchedPolicy", "DESCRIPTIONS", "EnvSpec", "Evaluation", "MixedTeamEnv",
           "ModelPolicy", "NeuralAdaptivePolicy", "POLICIES", "Policy", "PotentialFieldPolicy",
           "PredictAdapter", "bundle_config", "evaluate", "load_policy", "make_policy"]
