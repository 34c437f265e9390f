"""Preference-learned MPC: the objective parameters theta (eq:quad_cost) and the OSQP MPC law."""

from prefmpc_mpc.mpc import MPC, MPCSolution
from prefmpc_mpc.qp import prediction_matrices
from prefmpc_mpc.theta import InvalidThetaError, Theta

__all__ = ["MPC", "InvalidThetaError", "MPCSolution", "Theta", "prediction_matrices"]
