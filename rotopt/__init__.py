"""rotopt: differentiable design of rotation laws for rotating strapdown INS.

Importing rotopt turns on JAX float64 (``jax_enable_x64``): navigation errors over
24 h are resolved to micro-radians and millimetres, which float32 cannot hold.
"""

import jax

jax.config.update("jax_enable_x64", True)

from rotopt import calibration, earth, imu, kalman, laws, motion, observability, rotations, strapdown  # noqa: E402
from rotopt.imu import ImuErrors, ImuPrior  # noqa: E402
from rotopt.propagate import PropagationResult, covariance, propagate  # noqa: E402

__all__ = [
    "ImuErrors",
    "ImuPrior",
    "PropagationResult",
    "calibration",
    "covariance",
    "earth",
    "imu",
    "kalman",
    "laws",
    "motion",
    "observability",
    "propagate",
    "rotations",
    "strapdown",
]
__version__ = "0.1.0"
