"""Rotation laws: the gimbal contract, the law families and the classic library."""

from rotopt.laws.base import AbstractRotationLaw, GimbalState, chain_dcm, chain_rate_s
from rotopt.laws.continuous import ContinuousRotation
from rotopt.laws.fixed import NoRotation
from rotopt.laws.flips import FlipSequence
from rotopt.laws.library import defaults, describe, get, names

__all__ = [
    "AbstractRotationLaw",
    "ContinuousRotation",
    "FlipSequence",
    "GimbalState",
    "NoRotation",
    "chain_dcm",
    "chain_rate_s",
    "defaults",
    "describe",
    "get",
    "names",
]
