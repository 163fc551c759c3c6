"""Four-channel bilateral control: the law (`bilateral`), reference sources (`reference`) and the
robosuite composite controller "BILATERAL" (`composite`, registered on import)."""

from ssm_imitation.control.bilateral import ArmBinding, BilateralLaw, BilateralParams
from ssm_imitation.control.composite import BilateralCompositeController, controller_config
from ssm_imitation.control.reference import LeaderReference, PolicyReference

__all__ = [
    "ArmBinding",
    "BilateralCompositeController",
    "BilateralLaw",
    "BilateralParams",
    "LeaderReference",
    "PolicyReference",
    "controller_config",
]
