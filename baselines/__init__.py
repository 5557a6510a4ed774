"""Reference policies (the thesis's controllers) behind one small policy protocol.

>>> import fleet_env, baselines
>>> env = fleet_env.parallel_env(n_followers=3, scenario="thesis_s2")
>>> policy = baselines.make_policy("pf_fbl_ff", env)
>>> obs, infos = env.reset(seed=0); policy.reset(seed=0)
>>> obs, rewards, terms, truncs, infos = env.step(policy.act(obs))

``baselines.POLICIES`` lists the names: ``pf_fbl`` (C1), ``pf_fbl_ff`` (C1-FF),
``nn_adaptive`` (C2) and ``nn_pd`` (C2-PD). ``act_batch`` runs many environments at once;
:mod:`baselines.rollout` and :mod:`baselines.metrics` evaluate any policy in a batched
rollout; :mod:`baselines.sb3` adapts to and from Stable-Baselines3's ``predict``.

Learning: :func:`baselines.evaluate` compares any policies paired over fixed seeds
(:mod:`baselines.evaluation`); :mod:`baselines.training` trains SB3 PPO (one policy shared by
the followers) and SAC (centralized); :func:`baselines.load_policy` turns a trained policy
bundle into a policy; ``gym.make("baselines:baselines/MixedTeam-v0")`` is one learning
follower among reference-controlled ones (:mod:`baselines.mixed_team`, registered on import);
:mod:`baselines.rllib_ppo` is the Ray RLlib multi-agent example.
"""

from baselines.adaptive import NeuralAdaptivePolicy
from baselines.evaluation import Evaluation, evaluate
from baselines.formation import PotentialFieldPolicy
from baselines.learned import load_policy
from baselines.mixed_team import MixedTeamEnv, register_envs
from baselines.policy import BatchedPolicy, EnvSpec, Policy
from baselines.registry import DESCRIPTIONS, POLICIES, make_policy
from baselines.sb3 import ModelPolicy, PredictAdapter

register_envs()

__all__ = ["BatchedPolicy", "DESCRIPTIONS", "EnvSpec", "Evaluation", "MixedTeamEnv",
           "ModelPolicy", "NeuralAdaptivePolicy", "POLICIES", "Policy", "PotentialFieldPolicy",
           "PredictAdapter", "evaluate", "load_policy", "make_policy"]
