"""A minimal joint-space PID used as an independent test controller for the plants."""

from __future__ import annotations

import numpy as np

KP, KD, TAU_D = 5e5, 1000.0, 1e-3  # joint PD: [N/m], [N s/m], derivative filter [s]
DT = 1e-3  # control period [s]


class JointPID:
    """Joint PIDs on carriage readings with a first-order filtered derivative.

    Args:
        ki: integral gain [N/(m s)] (0: PD).
        active: which joints are driven, shape (4,) of 0/1.
        kp, kd: proportional [N/m] and derivative [N s/m] gains.
    """

    def __init__(self, ki: float = 0.0, active: object = (1, 1, 1, 1), *, kp: float = KP,
                 kd: float = KD) -> None:
        self.ki, self.kp, self.kd = ki, kp, kd
        self.active = np.asarray(active, dtype=float)
        self.prev: np.ndarray | None = None
        self.integral = np.zeros(4)
        self.deriv = np.zeros(4)

    def __call__(self, encoders: np.ndarray, q_ref: np.ndarray) -> np.ndarray:
        e = q_ref - encoders
        de = np.zeros(4) if self.prev is None else (e - self.prev) / DT
        self.deriv += DT / (DT + TAU_D) * (de - self.deriv)
        self.prev = e
        self.integral += e * DT
        return self.active * (self.kp * e + self.kd * self.deriv + self.ki * self.integral)
