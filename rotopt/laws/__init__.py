"""Rotation laws: the gimbal contract, the law families and the classic library."""

from rotopt.laws.base import AbstractRotationLaw, GimbalState, chain_dcm, chain_kinematics, timing_s
from rotopt.laws.continuous import ContinuousRotation
from rotopt.laws.designable import AbstractDesignableLaw, DesignedFlips, FourierLaw, partition, trainable
from rotopt.laws.fixed import NoRotation
from rotopt.laws.flips import FlipSequence, compact, retrace, split_flips, variants, zero_mean_orientation
from rotopt.laws.gimbal_limits import GimbalLimits, LimitCheck, LimitsReport
from rotopt.laws.io import fingerprint, load, save
from rotopt.laws.library import defaults, describe, get, named_or_file, names, unknown_laws
from rotopt.laws.sampled import SampledLaw, sample

__all__ = [
    "AbstractDesignableLaw",
    "AbstractRotationLaw",
    "ContinuousRotation",
    "DesignedFlips",
    "FourierLaw",
    "FlipSequence",
    "GimbalLimits",
    "GimbalState",
    "LimitCheck",
    "LimitsReport",
    "NoRotation",
    "chain_dcm",
    "chain_kinematics",
    "compact",
    "defaults",
    "describe",
    "fingerprint",
    "get",
    "load",
    "named_or_file",
    "names",
    "partition",
    "retrace",
    "split_flips",
    "SampledLaw",
    "sample",
    "save",
    "timing_s",
    "trainable",
    "unknown_laws",
    "variants",
    "zero_mean_orientation",
]
