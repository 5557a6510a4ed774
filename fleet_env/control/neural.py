"""NN adaptive tracking law for unknown dynamics, SPEC §6.1-§6.3 (thesis 3.58-3.64, 4.82-4.91,
corrected; Lewis, Yesildirek & Liu 1996).

ν-space filtered error (SPEC §6.2, erratum 44): with ``e = p_d - p`` and the corrected
``r = e_dot + Lambda_e e`` (erratum 42),

``nu_r = J^-1 (p_d_dot + Lambda_e e)``, ``r_nu = nu_r - nu = J^-1 r`` (check 6.3b),
``nu_r_dot = omega (dJ^-1/dtheta)(p_d_dot + Lambda_e e) + J^-1 (p_d_ddot + Lambda_e e_dot)``,
``e_dot = p_d_dot - J nu``; and ``M_bar r_nu_dot = -V_bar r_nu - B_bar tau + f + tau_d`` with
``f = M_bar nu_r_dot + V_bar nu_r + F_bar(nu)`` (check 6.3).

Two-layer sigmoid net ``f_hat = W^T sigma_bar(V^T x)``, ``x = [1, nu_r, nu_r_dot, nu]`` (R^7),
``sigma_bar = [1; sigma(z)]``; control ``B_bar tau = f_hat + K_r r_nu``; e-modification tuning

``W_dot = F sigma_bar r_nu^T - F sigma_bar' V^T x r_nu^T - kappa F ||r_nu|| W``,
``V_dot = G x (sigma_bar'^T W r_nu)^T - kappa G ||r_nu|| V``,
``sigma_bar' = [0; diag(sigma (1 - sigma))]`` (corrected (3.64), erratum 22),

integrated with forward Euler at the control rate, with the leakage's ``||r_nu||`` capped at
``1 / (h F kappa)`` for W (``1 / (h G kappa)`` for V), h the control step: the exact
leakage ``W_dot = -kappa F ||r_nu|| W`` decays W towards 0 and never flips its sign, while an
explicit step with ``h F kappa ||r_nu|| > 1`` flips and, beyond 2, amplifies it (C2 then
diverged when obstacle repulsion made ``r_nu`` jump, docs/obstacles.md). Below the cap
(``||r_nu|| <= 2`` m/s at the default gains and 0.05 s) the step is the plain Euler step,
bit for bit. Shapes: ``W`` (..., N_h + 1, 2),
``V`` (..., 7, N_h), vectors (..., 2); ``F = F I``, ``G = G I``, ``Lambda_e = Lambda_e I``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.special import expit

from fleet_env.control.filter import (apply_filter, apply_filter_inverse,
                                      apply_filter_inverse_derivative)
from fleet_env.validation import check_count, check_flag, check_pair, check_positive

INPUT_SIZE = 7   # x = [1, nu_r (2), nu_r_dot (2), nu (2)], SPEC §6.2


@dataclass(frozen=True, kw_only=True)
class NeuralGains:
    """Gains of the NN tracking law, SPEC §6.3 (controller C2; C2-PD with ``learning=False``).

    Attributes
    ----------
    hidden_units : N_h
    output_rate, hidden_rate : F and G of the tuning laws (F I, G I)
    e_modification : kappa
    error_slope : Lambda_e of the filtered error ``r = e_dot + Lambda_e e`` [1/s]
    error_gain : diagonal of K_r [N s/m, N m s/rad]
    initial_hidden_range : V(0) ~ U[-a, a] (W(0) = 0: the law starts as a pure PD)
    learning : tune the weights (C2) or keep ``W = 0`` (C2-PD)
    """

    hidden_units: int = 10
    output_rate: float = 20.0
    hidden_rate: float = 20.0
    e_modification: float = 0.5
    error_slope: float = 2.0
    error_gain: tuple[float, float] = (40.0, 20.0)
    initial_hidden_range: float = 0.5
    learning: bool = True

    def __post_init__(self) -> None:
        check_count("NeuralGains.hidden_units", self.hidden_units, 1)
        check_positive("NeuralGains.error_slope", self.error_slope)
        for name in ("output_rate", "hidden_rate", "e_modification", "initial_hidden_range"):
            check_positive(f"NeuralGains.{name}", getattr(self, name), allow_zero=True)
        check_pair("NeuralGains.error_gain", self.error_gain, allow_zero=False)
        check_flag("NeuralGains.learning", self.learning)

    def inner_bandwidth(self, inertia: np.ndarray) -> float:
        """Slowest inner rate ``lambda_in = min(Lambda_e, K_r1/M_bar11, K_r2/M_bar22)``
        [1/s], SPEC §6.4, for an estimate of ``M_bar``'s diagonal (a design-time number)."""
        rates = np.asarray(self.error_gain) / np.asarray(inertia)
        return float(min(self.error_slope, *rates))


def tracking_reference(theta: np.ndarray, nu: np.ndarray, error: np.ndarray,
                       desired_velocity: np.ndarray, desired_acceleration: np.ndarray,
                       error_slope: float, offset: float
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``nu_r``, ``nu_r_dot`` and ``r_nu`` (each (..., 2)) of SPEC §6.2 (kinematics only).

    Parameters
    ----------
    theta : (...) heading [rad]; nu : (..., 2) body velocities [m/s, rad/s]
    error : (..., 2) ``e = p_d - p`` [m]
    desired_velocity, desired_acceleration : (..., 2) ``p_d_dot`` [m/s], ``p_d_ddot`` [m/s^2]
    error_slope : Lambda_e [1/s]; offset : d [m]
    """
    error_rate = desired_velocity - apply_filter(theta, nu, offset)
    target = desired_velocity + error_slope * error
    nu_r = apply_filter_inverse(theta, target, offset)
    nu_r_dot = (nu[..., 1:2] * apply_filter_inverse_derivative(theta, target, offset)
                + apply_filter_inverse(theta, desired_acceleration + error_slope * error_rate,
                                       offset))
    return nu_r, nu_r_dot, nu_r - nu


def network_input(nu_r: np.ndarray, nu_r_dot: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """``x = [1, nu_r, nu_r_dot, nu]`` (..., 7), SPEC §6.2 (what ``f`` depends on)."""
    return np.concatenate((np.ones(nu.shape[:-1] + (1,)), nu_r, nu_r_dot, nu), axis=-1)


def network_output(W: np.ndarray, V: np.ndarray, x: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``f_hat = W^T sigma_bar(V^T x)`` (..., 2), with the hidden pre-activations ``z = V^T x``
    and activations ``sigma(z)`` (each (..., N_h)); thesis (3.58) with the bias outside the sum
    (erratum 20) and the transpose of erratum 45."""
    z = np.einsum("...ih,...i->...h", V, x)
    sigma = expit(z)
    f_hat = W[..., 0, :] + np.einsum("...hk,...h->...k", W[..., 1:, :], sigma)
    return f_hat, z, sigma


def sigmoid_derivative(sigma: np.ndarray) -> np.ndarray:
    """``sigma'(z) = sigma (1 - sigma)``, the corrected thesis (3.64) (SPEC check 6.1)."""
    return sigma * (1.0 - sigma)


def leakage_caps(step: float, output_rate: float, hidden_rate: float,
                 e_modification: float) -> tuple[float, float]:
    """The largest ``||r_nu||`` the leakage of W and of V sees in an Euler step of ``step``
    [s]: ``1 / (h F kappa)`` and ``1 / (h G kappa)`` (infinite without leakage or step)."""
    def cap(rate: float) -> float:
        scale = step * rate * e_modification
        return 1.0 / scale if scale > 0.0 else np.inf
    return cap(output_rate), cap(hidden_rate)


def tuning_rates(W: np.ndarray, V: np.ndarray, x: np.ndarray, z: np.ndarray,
                 sigma: np.ndarray, r_nu: np.ndarray, *, output_rate: float,
                 hidden_rate: float, e_modification: float, step: float = 0.0
                 ) -> tuple[np.ndarray, np.ndarray]:
    """``W_dot`` (..., N_h + 1, 2) and ``V_dot`` (..., 7, N_h) of SPEC §6.3 (e-modification).

    ``z``/``sigma`` are from :func:`network_output` for the same ``W, V, x``. ``step``: the
    Euler step [s] the rates are for (its leakage caps, :func:`leakage_caps`; 0: uncapped).
    """
    slope = sigmoid_derivative(sigma)
    r_norm = np.sqrt(np.einsum("...k,...k->...", r_nu, r_nu))[..., None, None]
    cap_w, cap_v = leakage_caps(step, output_rate, hidden_rate, e_modification)
    # sigma_bar - sigma_bar' V^T x = [1; sigma - sigma (1 - sigma) z]
    activation = np.concatenate((np.ones(z.shape[:-1] + (1,)), sigma - slope * z), axis=-1)
    W_dot = output_rate * (activation[..., :, None] * r_nu[..., None, :]
                           - e_modification * np.minimum(r_norm, cap_w) * W)
    # sigma_bar'^T W r_nu = sigma (1 - sigma) * (W[1:] r_nu): the bias row has no slope
    backprop = slope * np.einsum("...hk,...k->...h", W[..., 1:, :], r_nu)
    V_dot = hidden_rate * (x[..., :, None] * backprop[..., None, :]
                           - e_modification * np.minimum(r_norm, cap_v) * V)
    return W_dot, V_dot
