"""Stage geometry, kinematics and misalignment (numpy only: light to import)."""

from .geometry import JOINT_NAMES, Limb, grubler_mobility, paper_limbs, perturb_limbs
from .inertia import task_inertia
from .kinematics import ForwardResult, Stage, paper_stage
from .misalignment import MisalignmentFit, misalignment, misalignment_fit, misalignment_paper

__all__ = [
    "JOINT_NAMES",
    "ForwardResult",
    "Limb",
    "Stage",
    "grubler_mobility",
    "MisalignmentFit",
    "misalignment",
    "misalignment_fit",
    "misalignment_paper",
    "paper_limbs",
    "paper_stage",
    "perturb_limbs",
    "task_inertia",
]
