"""``visalign demo``: the main job on the built-in simulated stage.

Until the closed loop is part of this build, the demo runs what exists: the paper's Fig. 14
case through the kinematics (IK of the misalignment, 3-axis FK back, the internal mode).
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from ..pose import Pose2D
from ..stage import paper_stage


def configure(parser: argparse.ArgumentParser) -> None:
    """Register the demo arguments."""
    parser.add_argument("--compare", action="store_true",
                        help="also run the paper's 3-axis recipe (closed loop only)")


def fig14_pose(h: float = 0.15) -> Pose2D:
    """The paper's Fig. 14 start: Δx 750 µm, Δy 25 µm, Δφ with h(cos + sin − 1)/2 = −617.6 µm."""
    c = -617.6e-6
    phi = math.asin((1 + 2 * c / h) / math.sqrt(2)) - math.pi / 4
    return Pose2D(750e-6, 25e-6, phi)


def run(args: argparse.Namespace) -> int:
    """Print the Fig. 14 kinematics report."""
    stage = paper_stage()
    pose = fig14_pose()
    q = stage.inverse(pose)
    print("visalign demo — kinematics only (the closed loop is not part of this build yet)")
    print(f"misalignment: Δx {pose.x * 1e6:.1f} µm, Δy {pose.y * 1e6:.1f} µm, "
          f"Δφ {pose.phi * 1e3:.4f} mrad")
    print("IK (U, V, W, X) [µm]: " + ", ".join(f"{v * 1e6:.1f}" for v in q))
    back = stage.forward_3axis(q[:3])
    print(f"3-axis FK from (U, V, W): Δx {back.x * 1e6:.2f} µm, Δy {back.y * 1e6:.2f} µm "
          "(paper Fig. 14: 750.0, 25.0)")
    u, v, w, x = q
    print(f"closure U + W − V − X = {(u + w - v - x) * 1e6:.2e} µm; internal mode n = "
          f"{np.array2string(stage.internal_mode(pose), precision=3)}")
    return 0
