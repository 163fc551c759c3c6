"""Four-channel bilateral control (law, reference sources, robosuite composite controller "BILATERAL")."""

from ssm_imitation.control.bilateral import ArmBinding, BilateralLaw, BilateralParams
from ssm_imitation.control.reference import LeaderReference, PolicyReference

__all__ = ["ArmBinding", "BilateralLaw", "BilateralParams", "LeaderReference", "PolicyReference"]
