"""The servo design's knobs (:class:`ServoTuning`) and the tunings the offline search found.

:data:`DEFAULT_TUNING` (task axes) and :data:`JOINT_TUNING` (joint axes) are the defaults of
:func:`~.design.design_servo` and :func:`~.design.design_joint_servo` at the default control
period :data:`DEFAULT_DT`; :data:`LOW_DAMPING_TUNING` is the alternative for less damped limbs
and :data:`PERIOD_STUDY` the tunings of the control-period study. How they were found, and
what the knobs do in the design, is in :mod:`.design` and :mod:`.tune`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..._validate import finite, positive
from ...exceptions import ParameterError

#: default control period [s] (4 kHz)
DEFAULT_DT = 2.5e-4


@dataclass(frozen=True)
class ServoTuning:
    """The design knobs; ratios are relative to the bandwidth W = 2π·``bandwidth``.

    Attributes:
        bandwidth: natural frequency of the placed dominant pole pair [Hz].
        damping: damping ratio ζ of that pair [-] (< 1).
        real_pole: the third placed pole at −``real_pole``·W [-].
        observer: observer pole natural frequency ω_o / W [-].
        observer_damping: observer pole damping ratio ζ_o [-].
        filter_pole: filter pole natural frequency ω_d / W [-] (Tustin, not pre-warped).
        filter_pole_damping: filter pole damping ratio [-].
        filter_zero: filter zero natural frequency ω_n / W [-]; None: a plain low-pass.
        filter_zero_damping: filter zero damping ratio [-] (unused for a low-pass).
        integral_share: the integral term alone may command at most this share of the
            axis's acceleration capacity [-] (anti-windup clamp).
    """

    bandwidth: float
    damping: float
    real_pole: float
    observer: float
    observer_damping: float
    filter_pole: float
    filter_pole_damping: float
    filter_zero: float | None = None
    filter_zero_damping: float = 1.0
    integral_share: float = 0.5

    def __post_init__(self) -> None:
        for name in ("bandwidth", "real_pole", "observer", "observer_damping", "filter_pole",
                     "filter_pole_damping", "filter_zero_damping", "integral_share"):
            positive(getattr(self, name), name)
        if not 0.0 < finite(self.damping, "damping") < 1.0:
            raise ParameterError("damping must be in (0, 1)", name="damping",
                                 value=self.damping)
        if self.filter_zero is not None:
            positive(self.filter_zero, "filter_zero")

    @property
    def omega(self) -> float:
        """W = 2π·bandwidth [rad/s]."""
        return 2.0 * math.pi * self.bandwidth

    def target_poles(self) -> np.ndarray:
        """The three placed continuous-time poles [rad/s], complex, shape (3,)."""
        w, z = self.omega, self.damping
        wd = w * math.sqrt(1.0 - z * z)
        return np.array([complex(-z * w, wd), complex(-z * w, -wd),
                         complex(-self.real_pole * w, 0.0)])


#: the default tuning for dt = 0.25 ms, found by :func:`~.tune.search_tuning` with
#: ``zeros=True`` (seed 0; values rounded to 4 digits): dominant poles at 31.7 Hz; observer
#: at 208 Hz; the filter's zeros at 329 Hz (ζ 0.21) and poles at 824 Hz (ζ 0.95) make a
#: phase-lead section over the limb-mode band (+50° to +90° from 340 Hz to 1.1 kHz, gain
#: rising to ×6.3 at Nyquist, a dip to ×0.4 near 320 Hz), so the collocated limb mode keeps
#: its passive damping under the delay instead of being driven unstable (phase
#: stabilisation). Worst decay over the family 0.886 per ms; stable down to a limb damping
#: ratio of ≈ 0.022 with one period of delay (0.05 nominal).
DEFAULT_TUNING = ServoTuning(bandwidth=31.68, damping=0.9715, real_pole=1.308, observer=6.567,
                             observer_damping=0.3517, filter_pole=26.02,
                             filter_pole_damping=0.9481, filter_zero=10.39,
                             filter_zero_damping=0.2122)

#: the default tuning of a SISO joint axis (the joint-PID baselines), found by the same
#: search on the joint's two-mass family (``kind="joint"``, ``zeros=True``, seed 0): the
#: same structure — dominant poles at 25.4 Hz, observer at 205 Hz, a phase-lead filter with
#: a sharp zero pair at 342 Hz (ζ 0.068) and poles at 848 Hz. Worst decay over the joint
#: family 0.889 per ms. The joint's own model differs from a task axis's (the carriage is
#: 39 % of the rigid joint mass, against 43 % on x and 69 % on φ), hence its own tuning.
JOINT_TUNING = ServoTuning(bandwidth=25.37, damping=0.9727, real_pole=3.153, observer=8.093,
                           observer_damping=0.1483, filter_pole=33.42,
                           filter_pole_damping=0.9393, filter_zero=13.48,
                           filter_zero_damping=0.06769)


#: an alternative for limbs that may be less damped than assumed: the same search with the
#: robustness check at a limb damping ratio of 0.01 instead of 0.025 (``low_damping=0.01``).
#: Its filter is a low-pass (poles at 270 Hz, ζ 0.34) with a shallow notch near 880 Hz: the
#: limb mode is gain-stabilised. It still decays at ζ = 0.01 (≤ 0.99 per ms) but reaches
#: only 0.913 per ms over the nominal-damping family, which misses the 0.9 target.
LOW_DAMPING_TUNING = ServoTuning(bandwidth=22.71, damping=0.8748, real_pole=1.546,
                                 observer=8.572, observer_damping=0.4948, filter_pole=11.90,
                                 filter_pole_damping=0.3438, filter_zero=38.60,
                                 filter_zero_damping=0.1771)


#: the control-period study: the tuning the same search (``zeros=True``, seed 0, same
#: constraints) found per period [s], rounded to 4 digits; worst decay over the family
#: 0.924 per ms at 1 ms, 0.906 at 0.5 ms, 0.886 at 0.25 ms (only 0.25 ms meets ≤ 0.9);
#: ``benchmarks/servo_margins.py`` re-evaluates each
PERIOD_STUDY: dict[float, ServoTuning] = {
    1e-3: ServoTuning(bandwidth=21.26, damping=0.8760, real_pole=1.166, observer=9.092,
                      observer_damping=0.2195, filter_pole=28.41, filter_pole_damping=0.6320,
                      filter_zero=38.00, filter_zero_damping=0.4198),
    5e-4: ServoTuning(bandwidth=25.56, damping=0.8251, real_pole=1.389, observer=17.58,
                      observer_damping=1.035, filter_pole=9.005, filter_pole_damping=0.2801,
                      filter_zero=15.91, filter_zero_damping=0.2772),
    DEFAULT_DT: DEFAULT_TUNING,
}


__all__ = ["DEFAULT_DT", "DEFAULT_TUNING", "JOINT_TUNING", "LOW_DAMPING_TUNING", "PERIOD_STUDY",
           "ServoTuning"]
