"""rotopt: differentiable design of rotation laws for rotating strapdown INS.

Importing rotopt turns on JAX float64 (``jax_enable_x64``): navigation errors over
24 h are resolved to micro-radians and millimetres, which float32 cannot hold. It also selects
XLA's classic CPU fusion emitters where JAX has not started yet
(:func:`rotopt.fusion.use_classic_emitters`): rotopt's kernels compile faster with them.
"""

import jax

from rotopt import fusion

fusion.use_classic_emitters()
jax.config.update("jax_enable_x64", True)

from rotopt import (  # noqa: E402
    batch,
    calibration,
    coefficients,
    earth,
    error_dynamics,
    expected_error,
    floor,
    imu,
    kalman,
    laws,
    metrics,
    motion,
    noise,
    observability,
    propagator,
    rotations,
    strapdown,
    units,
)
from rotopt.expected_error import CovarianceResult, covariance  # noqa: E402
from rotopt.floor import FloorResult, excess_m, invariant_floor  # noqa: E402
from rotopt.imu import ImuErrors, ImuPrior  # noqa: E402
from rotopt.kalman import FilterResult  # noqa: E402
from rotopt.propagator import PropagationResult, propagate  # noqa: E402
from rotopt.strapdown import SimulationResult  # noqa: E402

__all__ = [
    "CovarianceResult",
    "FilterResult",
    "FloorResult",
    "ImuErrors",
    "ImuPrior",
    "PropagationResult",
    "SimulationResult",
    "batch",
    "calibration",
    "coefficients",
    "covariance",
    "earth",
    "excess_m",
    "error_dynamics",
    "expected_error",
    "floor",
    "imu",
    "invariant_floor",
    "kalman",
    "laws",
    "metrics",
    "motion",
    "noise",
    "observability",
    "propagate",
    "propagator",
    "rotations",
    "strapdown",
    "units",
]
__version__ = "0.1.0"
