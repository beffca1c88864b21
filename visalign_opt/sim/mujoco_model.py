"""An independent MuJoCo model of a 4PPR stage.

It cross-checks the plant's kinematics, signs and controller logic (not its compliance:
MuJoCo's limbs are soft constraints).

Each limb is a carriage body on a slide joint along the active axis a_i, a slider body on a
perpendicular slide, and a ``connect`` equality pinning the slider to the platform corner;
the platform has slide x, slide y and hinge z joints. The carriage slide's position is the
joint coordinate q_i of :meth:`Stage.inverse` (its body sits at the home corner and the
joint's ``ref`` is the home value of q_i). Following
DESIGN §5: constraints are stiffened (solref/solimp), the time step is 0.25 ms, noslip
iterations are on, and readings are taken after ``mj_forward``. Measured: without friction
the connect residual (carriage slide vs Stage.inverse of the platform) stays near 1 nm during
PD-driven moves; with ``frictionloss`` on it grows to ~30 nm (the friction rows share the soft
solver), and without noslip a 6.5 N push against 7 N friction creeps by 0.6 mm in 0.3 s
(5e-11 m with noslip and the stiff friction reference used here).

``mujoco`` is an optional dependency (the ``test`` extra); it is imported on first use.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .._validate import as_array, positive
from ..exceptions import ParameterError
from ..params import PlantParams
from ..pose import Pose2D
from ..stage import Stage, paper_stage

#: connect constraints: time constant [s] and damping ratio, impedance (dmin dmax width)
SOLREF = "0.0005 1"
SOLIMP = "0.9999 0.9999 0.001"
TIMESTEP = 2.5e-4
SLIDER_MASS = 1e-3  # the passive slider of each limb [kg]


def _vec(v: Any) -> str:
    return " ".join(f"{float(x):.17g}" for x in v)


def build_mjcf(stage: Stage | None = None, params: PlantParams | None = None, *,
               timestep: float = TIMESTEP) -> str:
    """MJCF text of ``stage`` with the masses, force limit and friction of ``params``.

    Friction is MuJoCo's joint ``frictionloss`` at the static level (no Stribeck drop) plus the
    viscous term; backlash, end stops and limb compliance are not modelled here.
    """
    stage = paper_stage() if stage is None else stage
    p = PlantParams() if params is None else params
    if not isinstance(stage, Stage):
        raise ParameterError(f"stage must be a Stage, got {type(stage).__name__}", name="stage")
    if not isinstance(p, PlantParams):
        raise ParameterError(f"params must be PlantParams, got {type(p).__name__}",
                             name="params")
    if stage.n_limbs != 4:
        raise ParameterError("the MuJoCo model needs a 4-limb stage", name="stage")
    timestep = positive(timestep, "timestep")
    iz = p.inertia
    limbs_xml, eq_xml, act_xml = [], [], []
    q_home = stage.inverse(Pose2D(), check=False)
    for i, limb in enumerate(stage.limbs):
        a = np.asarray(limb.axis)
        perp = np.array([-a[1], a[0]])
        # the carriage body sits at the home corner; `ref` makes its slide read Stage.inverse
        limbs_xml.append(f"""
    <body name="carriage{i}" pos="{_vec(limb.attach)} 0">
      <joint name="q{i}" type="slide" axis="{_vec(a)} 0" ref="{q_home[i]:.17g}"
             damping="{p.friction_viscous}" frictionloss="{p.friction_static}"
             solreffriction="{SOLREF}" solimpfriction="{SOLIMP}"/>
      <inertial pos="0 0 0" mass="{p.carriage_mass}" diaginertia="1e-4 1e-4 1e-4"/>
      <body name="slider{i}">
        <joint name="s{i}" type="slide" axis="{_vec(perp)} 0"/>
        <inertial pos="0 0 0" mass="{SLIDER_MASS}" diaginertia="1e-7 1e-7 1e-7"/>
      </body>
    </body>""")
        eq_xml.append(f'    <connect body1="platform" body2="slider{i}" '
                      f'anchor="{_vec(limb.attach)} 0" solref="{SOLREF}" solimp="{SOLIMP}"/>')
        act_xml.append(f'    <motor name="u{i}" joint="q{i}" ctrllimited="true" '
                       f'ctrlrange="{-p.force_limit} {p.force_limit}"/>')
    return f"""<mujoco model="4ppr">
  <option timestep="{timestep}" gravity="0 0 0" integrator="implicitfast"
          noslip_iterations="5" tolerance="1e-12" iterations="200">
    <flag contact="disable"/>
  </option>
  <worldbody>
    <body name="platform">
      <joint name="px" type="slide" axis="1 0 0"/>
      <joint name="py" type="slide" axis="0 1 0"/>
      <joint name="pphi" type="hinge" axis="0 0 1"/>
      <inertial pos="0 0 0" mass="{p.platform_mass}" diaginertia="{iz} {iz} {iz}"/>
    </body>{"".join(limbs_xml)}
  </worldbody>
  <equality>
{chr(10).join(eq_xml)}
  </equality>
  <actuator>
{chr(10).join(act_xml)}
  </actuator>
</mujoco>
"""


class MujocoStage:
    """The stage as a MuJoCo model, stepped like :class:`~visalign_opt.sim.StagePlant`.

    Args:
        stage: geometry (default :func:`paper_stage`).
        params: masses, force limit, viscous friction and powered axes.
        timestep: MuJoCo time step [s].

    Attributes:
        model, data: the ``mujoco.MjModel`` and ``mujoco.MjData``.
    """

    def __init__(self, stage: Stage | None = None, params: PlantParams | None = None, *,
                 timestep: float = TIMESTEP) -> None:
        import mujoco

        self._mj = mujoco
        self.stage = paper_stage() if stage is None else stage
        self.params = PlantParams() if params is None else params
        self.model = mujoco.MjModel.from_xml_string(build_mjcf(self.stage, self.params,
                                                               timestep=timestep))
        self.data = mujoco.MjData(self.model)
        names = ["px", "py", "pphi"] + [f"q{i}" for i in range(4)] + [f"s{i}" for i in range(4)]
        self._adr = np.array([self.model.joint(n).qposadr[0] for n in names])
        self._dof = np.array([self.model.joint(n).dofadr[0] for n in names])
        self.reset()

    def reset(self, pose: Pose2D | None = None) -> None:
        """Put the platform at rest at ``pose`` (default home) with consistent limbs."""
        pose = Pose2D() if pose is None else pose
        q = self.stage.inverse(pose, check=False)
        corners = pose.apply(np.array([limb.attach for limb in self.stage.limbs]))
        qpos = np.zeros(self.model.nq)
        qpos[self._adr[:3]] = pose.as_array()
        qpos[self._adr[3:7]] = q
        for i, limb in enumerate(self.stage.limbs):
            a = np.asarray(limb.axis)
            qpos[self._adr[7 + i]] = float(np.array([-a[1], a[0]]) @ (corners[i] - limb.attach))
        self._mj.mj_resetData(self.model, self.data)
        self.data.qpos[:] = qpos
        self._mj.mj_forward(self.model, self.data)

    @property
    def t(self) -> float:
        """Simulated time [s]."""
        return float(self.data.time)

    @property
    def pose(self) -> Pose2D:
        """Platform pose."""
        x, y, phi = self.data.qpos[self._adr[:3]]
        return Pose2D(float(x), float(y), float(phi))

    @property
    def carriage(self) -> np.ndarray:
        """Carriage slide positions (U, V, W, X) [m], shape (4,)."""
        return self.data.qpos[self._adr[3:7]].copy()

    @property
    def velocity(self) -> np.ndarray:
        """Platform velocity (ẋ, ẏ, φ̇), shape (3,)."""
        return self.data.qvel[self._dof[:3]].copy()

    def encoders(self, resolution: float | None = None) -> np.ndarray:
        """Carriage readings [m] quantised like the plant's encoders (default its params)."""
        res = self.params.encoder_resolution if resolution is None else resolution
        c = self.carriage
        return c if res <= 0 else np.round(c / res) * res

    def step(self, u: Any, dt: float = 1e-3) -> None:
        """Hold motor forces ``u`` [N] (4,) for ``dt`` [s] (a whole number of time steps)."""
        ctrl = as_array(u, "u", (4,))
        n = max(1, round(positive(dt, "dt") / self.model.opt.timestep))
        if not math.isclose(n * self.model.opt.timestep, dt, rel_tol=1e-9):
            raise ParameterError(f"dt = {dt} is not a multiple of the MuJoCo time step "
                                 f"{self.model.opt.timestep}", name="dt", value=dt)
        self.data.ctrl[:] = ctrl * np.array(self.params.powered, dtype=float)
        for _ in range(n):
            self._mj.mj_step(self.model, self.data)
        self._mj.mj_forward(self.model, self.data)  # readings of the current state


__all__ = ["MujocoStage", "build_mjcf"]
