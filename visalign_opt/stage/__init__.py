"""Stage geometry, kinematics and misalignment (numpy only: light to import)."""

from .geometry import JOINT_NAMES, Limb, grubler_mobility, paper_limbs, perturb_limbs
from .kinematics import ForwardResult, Stage, paper_stage
from .misalignment import misalignment, misalignment_paper

__all__ = [
    "JOINT_NAMES",
    "ForwardResult",
    "Limb",
    "Stage",
    "grubler_mobility",
    "misalignment",
    "misalignment_paper",
    "paper_limbs",
    "paper_stage",
    "perturb_limbs",
]
