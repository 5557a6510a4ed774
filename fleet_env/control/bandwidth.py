"""The time-scale rule of SPEC §6.4: the outer formation loop must be slower than the inner
tracking loop (thesis §4.6.2, made quantitative).

``omega_o = sqrt(K_c / m)`` (reference model) and
``lambda_in = min(Lambda_e, K_r1 / M_bar11, K_r2 / M_bar22)`` (NN tracking loop, with a
design-time estimate of ``M_bar``). SPEC's rule is ``lambda_in / omega_o >= 2`` (>= 3 for
margin); its measured stability boundary for the closed variant lies between 1.24 (sustained
oscillation) and 1.75 (fine), and the default gains give 1.75.

Decision (measured with this implementation, S2, n = 3, unknown plant, C2, 20 Hz; see
``benchmarks/results/thesis_reproduction.md``): the rule is a *stability* requirement only
when the outer loop closes through the tracking loop, i.e. the ``"closed"`` variant, where
ratio 1.75 tracks to 9 mm, 1.54 degrades to 66 mm and 1.43 oscillates (0.42 m, J_tau 860).
So for ``"closed"`` a ratio below :data:`MINIMUM_RATIO` raises ``ValueError`` (building a
controller that oscillates is a configuration error) and one below :data:`RECOMMENDED_RATIO`
warns. The ``"hybrid"`` (default) and ``"open"`` variants evaluate the centre spring at the
virtual point; they stayed stable down to ratio 0.44 (2.4 mm at 1.24, 25 mm at 0.44), so
there a ratio below :data:`MINIMUM_RATIO` only warns (tracking degrades, stability does not).
The defaults (1.75, hybrid) pass silently. :func:`bandwidth_ratio` reports the number.
"""

from __future__ import annotations

import warnings

import numpy as np

from fleet_env.control.neural import NeuralGains
from fleet_env.control.reference import ReferenceGains

RECOMMENDED_RATIO = 2.0
MINIMUM_RATIO = 1.5


def bandwidth_ratio(reference: ReferenceGains, neural: NeuralGains, inertia: np.ndarray
                    ) -> float:
    """``lambda_in / omega_o`` of SPEC §6.4 for the given gains and an ``M_bar`` estimate."""
    return neural.inner_bandwidth(inertia) / reference.outer_bandwidth


def check_bandwidth(reference: ReferenceGains, neural: NeuralGains, inertia: np.ndarray
                    ) -> float:
    """Apply the rule (see the module docstring) and return the ratio.

    Raises
    ------
    ValueError
        naming the gains, if the ratio is below :data:`MINIMUM_RATIO` for the ``"closed"``
        variant. Lower ratios of the other variants, and closed ratios below
        :data:`RECOMMENDED_RATIO`, give a ``UserWarning``.
    """
    ratio = bandwidth_ratio(reference, neural, inertia)
    closed = reference.variant == "closed"
    if ratio >= (RECOMMENDED_RATIO if closed else MINIMUM_RATIO):
        return ratio
    message = (f"inner/outer bandwidth ratio lambda_in/omega_o = {ratio:.2f} (SPEC §6.4 rule: "
               f">= {RECOMMENDED_RATIO}): lambda_in = min(error_slope, error_gain / M_bar) = "
               f"{neural.inner_bandwidth(inertia):.2f} 1/s, omega_o = sqrt(center_gain / mass)"
               f" = {reference.outer_bandwidth:.2f} rad/s; raise NeuralGains.error_gain/"
               f"error_slope or lower ReferenceGains.center_gain")
    if closed and ratio < MINIMUM_RATIO:
        raise ValueError(message + f"; below {MINIMUM_RATIO} the 'closed' variant oscillates")
    effect = ("the 'closed' variant degrades" if closed
              else f"the {reference.variant!r} variant stays stable but tracks worse")
    warnings.warn(f"{message} ({effect})", UserWarning, stacklevel=3)
    return ratio
