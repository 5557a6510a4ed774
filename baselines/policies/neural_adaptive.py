"""Re-export of :mod:`fleet_env.control.policies.neural_adaptive` (C2, C2-PD)."""

from fleet_env.control.policies.neural_adaptive import NeuralAdaptivePolicy

__all__ = ["NeuralAdaptivePolicy"]
