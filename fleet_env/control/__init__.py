"""Control math of the thesis's reference controllers (pure, batched numpy over (..., N)).

* :mod:`~fleet_env.control.filter`: transformation filter J(theta), SPEC §2 (4.7-4.11);
* :mod:`~fleet_env.control.linearization`: feedback linearisation (4.5);
* :mod:`~fleet_env.control.potential`: grad U from one follower's local observation, SPEC §3.1;
* :mod:`~fleet_env.control.formation_law`: the Lyapunov law (4.79) and the feedforward of §4.3;
* :mod:`~fleet_env.control.reference`: the reference model (outer loop) of SPEC §6.4;
* :mod:`~fleet_env.control.neural`: the NN adaptive tracking law of SPEC §6;
* :mod:`~fleet_env.control.bandwidth`: the inner/outer time-scale rule of SPEC §6.4;
* :mod:`~fleet_env.control.velocity`: body-velocity tracking through (4.5) (action modes);
* :mod:`~fleet_env.control.fleet`: a late leader message brought forward, and slots turning
  with the leader (issue 12);
* :mod:`~fleet_env.control.avoidance`: Khatib's FIRAS obstacle repulsion that the reference
  controllers add to ``-grad U`` (issue 13, docs/obstacles.md).

The thesis's controllers as batched policies over observations are the subpackage
:mod:`fleet_env.control.policies` (imported on demand); ``baselines`` re-exports them. Nothing
here imports the env layer.
"""

from fleet_env.control.avoidance import (
                                         AvoidanceGains,
                                         lidar_points,
                                         point_forces,
                                         repulsion_force,
                                         repulsion_potential,
)
from fleet_env.control.bandwidth import (
                                         MINIMUM_RATIO,
                                         RECOMMENDED_RATIO,
                                         bandwidth_ratio,
                                         check_bandwidth,
)
from fleet_env.control.filter import (
                                         apply_filter,
                                         apply_filter_inverse,
                                         apply_filter_inverse_derivative,
                                         apply_filter_transpose,
                                         body_acceleration,
                                         filter_drift,
                                         filter_inverse,
                                         filter_inverse_derivative,
                                         filter_matrix,
)
from fleet_env.control.fleet import (
                                         extrapolate_leader,
                                         is_present,
                                         leader_turn_rate,
                                         observed_radius,
                                         rotate,
                                         slot_motion,
)
from fleet_env.control.formation_law import (
                                         FormationGains,
                                         feedforward_velocity,
                                         formation_acceleration,
)
from fleet_env.control.linearization import (
                                         body_forces,
                                         linearized_acceleration,
                                         linearizing_torques,
                                         nominal_inertia,
                                         velocity_coupling,
                                         wheel_torques,
)
from fleet_env.control.neural import (
                                         INPUT_SIZE,
                                         NeuralGains,
                                         network_input,
                                         network_output,
                                         sigmoid_derivative,
                                         tracking_reference,
                                         tuning_rates,
)
from fleet_env.control.potential import local_potential_gradient
from fleet_env.control.reference import (
                                         REFERENCE_VARIANTS,
                                         ReferenceGains,
                                         reference_acceleration,
                                         reference_energy,
)
from fleet_env.control.velocity import equivalent_velocity_command, velocity_loop_torques

__all__ = [
    "AvoidanceGains", "lidar_points", "point_forces", "repulsion_force", "repulsion_potential",
    "INPUT_SIZE", "MINIMUM_RATIO", "RECOMMENDED_RATIO", "REFERENCE_VARIANTS", "FormationGains",
    "NeuralGains", "ReferenceGains", "apply_filter", "apply_filter_inverse",
    "apply_filter_inverse_derivative", "apply_filter_transpose", "bandwidth_ratio",
    "body_acceleration", "body_forces", "equivalent_velocity_command", "linearized_acceleration",
    "velocity_loop_torques", "check_bandwidth", "extrapolate_leader", "feedforward_velocity",
    "filter_drift",
    "filter_inverse", "filter_inverse_derivative", "filter_matrix", "formation_acceleration",
    "is_present", "leader_turn_rate", "linearizing_torques", "local_potential_gradient",
    "network_input", "network_output", "nominal_inertia", "observed_radius",
    "reference_acceleration", "reference_energy", "rotate", "sigmoid_derivative",
    "slot_motion", "tracking_reference", "tuning_rates", "velocity_coupling",
    "wheel_torques",
]
