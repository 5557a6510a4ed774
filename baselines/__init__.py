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
"""

from baselines.adaptive import NeuralAdaptivePolicy
from baselines.formation import PotentialFieldPolicy
from baselines.policy import BatchedPolicy, EnvSpec, Policy
from baselines.registry import DESCRIPTIONS, POLICIES, make_policy
from baselines.sb3 import ModelPolicy, PredictAdapter

__all__ = ["BatchedPolicy", "DESCRIPTIONS", "EnvSpec", "ModelPolicy", "NeuralAdaptivePolicy",
           "POLICIES", "Policy", "PotentialFieldPolicy", "PredictAdapter", "make_policy"]
