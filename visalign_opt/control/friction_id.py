"""Online identification of each carriage's friction from the commanded forces and encoders.

:class:`FrictionIdentifier` takes, every control period, the motor forces that acted and the
encoder readings, and estimates per carriage i the parameters of

    F_fric,i(v) = sign(v) (F_c + (F_s − F_c) exp(−(v/v_s)²)) + σ v

with their standard deviations. It is recursive (normal equations of fixed size: O(1) memory,
each step's cost bounded), improves over the panels of a shift, and needs no dedicated
identification moves: it uses whatever the controller does (moves, settling dither, relief).

**How the estimate is formed.** Carriage i obeys m_c c̈ᵢ = uᵢ − fᵢ − F_fric,i with the limb
forces f unknown; the platform obeys M_p p̈ = Jᵀf + w with an unknown process wrench w. Split
f along the range of J and along its null vector n: f = J(JᵀJ)⁻¹(M_p p̈ − w) + s n, s = nᵀf
the internal force. The limb compression along n is what the encoders' closure shows:
s = k nᵀ(q − g(p)) + d nᵀq̇, and nᵀg(p) is a constant of the true geometry (U + W − V − X =
const for the paper's stage, a base offset included), so s = k nᵀq + d nᵀq̇ − s₀ with s₀
unknown. The platform's acceleration comes from a model of the platform on its limbs,
M_p p̈ = k JᵀJ (p_FK − p) + d JᵀJ (ṗ_FK − ṗ), driven by the encoders' linear FK p_FK and
stepped exactly each period (with a payload the platform-on-limbs mode drops to ≈ 180 Hz, where
p̈_FK is tens of newtons off; the model is exact for the linearised stage, its constant offset
−(JᵀJ)⁻¹w/k does not matter). This gives one measurement per carriage and period, linear in
the encoder and force sequences,

    y = ū − m_c q̈ − J(JᵀJ)⁻¹ M_p p̈ − n (k nᵀq + d nᵀq̇) = F_fric(v) − b,
    b = J(JᵀJ)⁻¹ w + s₀ n,

where b is a constant 4-vector that takes up the process wrench and the closure offset (and
is itself an output: nᵀb = s₀ makes the encoders an internal-force gauge,
:meth:`FrictionIdentifier.internal_force`). q̈ and q̇ are second and central differences of q,
ū the mean of the two periods' zero-order-held forces: the second difference is exactly the
triangle-weighted mean acceleration over the two periods, so the balance holds without a
velocity model. The samples are averaged over windows of N periods (triangular weights;
N = 8, 2 ms, by default); a window counts for carriage i only if every encoder increment in
it is at least ``min_counts`` counts the same way (it slid one way at a well-defined velocity,
away from reversals and sticking, where the friction is a reaction, not F_fric(v)). Each
accepted window adds the regressors (s, s·ē(v_s), v̄, −1, r̄) and ȳ to carriage i's normal
equations, with ē the window mean of exp(−(v/v_s)²) and r̄ the window's nominal inertial force
(its coefficient κ, the relative inertia error, absorbs a payload or carriage mass that the
nominal parameters miss).

The Stribeck velocity is nonlinear: a grid of K candidates (default 25 µm/s – 1.6 mm/s) shares
one set of normal equations (one column per candidate); every candidate's least-squares fit
and Gaussian evidence are solved when the estimate is read, and the estimate averages over the
candidates by their posterior weights (a log-normal prior about the nominal v_s), which gives
v_s and its spread (never below the grid's resolution) and folds the candidates' disagreement
into every covariance.

Breakaways can feed F_s (``breakaway_weight`` > 0; off by default): a carriage still for
``stuck_periods`` that then moves the same way for ``confirm_periods`` adds its last still
force balance (the static reaction as it broke loose) as a sample at v = 0⁺, if that force
changed by less than ``ramp_limit`` per period. Measured on the simulator it is not reliable:
in moves and in the dither the stuck force jumps by more than F_s within one period, so the
last still sample is anywhere below F_s.

A weak prior (the nominal friction; F_s − F_c in the nominal ratio to F_c, ± half of F_c)
keeps every estimate defined from the first step: with no data the estimate is the nominal
model with the prior's uncertainty, and parameters the data do not inform stay there, with
their prior standard deviation — the reported uncertainty says which ones the data have fixed.

**What limits it.**

* F_c needs each carriage to slide both ways (or the offset b is free): alignment moves go in
  random directions and the settling dither slides every carriage both ways, so a few panels
  suffice. σ needs a spread of sliding velocities (moves give 1–50 mm/s).
* F_s and v_s need data below about 2 v_s. At 4 kHz and 0.1 µm a window is "well defined"
  above ~0.8 mm/s = 8 v_s of the nominal guides, where exp(−(v/v_s)²) vanishes; moves and the
  dither cross the Stribeck region within a fraction of a period. Unless the guides' v_s is
  near or above 1 mm/s, F_s stays at the prior ratio to the identified F_c and v_s at its
  prior, with the prior's standard deviations.
* The platform model is linear, at the home pose, with the nominal masses, stiffness and
  damping: a stiffness error shifts its mode (a resonance the servo excites then shows as
  noise) and scales the n-part of the limb force the closure reads; the closure gauge reads
  s to ≈ k·res/√3 per sample (0.6 N at 20 N/µm and 0.1 µm).
* b is taken as constant: a process force that changes, or thermal drift of the closure,
  biases F_c until :meth:`FrictionIdentifier.release_offset` (or ``forgetting`` < 1) lets
  it go. A process force that ripples is noise.

**Calling it from a controller.** Build once with the nominal stage and parameters; every
period call ``identifier.update(u_applied, q)`` with the forces that acted during the period
that ended at the reading ``q`` (with a drive delay of d periods: the command computed d
periods before; after saturation; 0 for an unpowered axis) — 1–2 µs. Read
``identifier.estimate`` when a move ends (solved lazily when new data came, ~0.2 ms):
``estimate.friction(v)`` for the feed-forward, ``estimate.static + 2 estimate.static_std`` for
a dither that must slide every carriage, and ``identifier.internal_force(q)`` for a relief
that ends at nᵀf = 0. Call :meth:`FrictionIdentifier.interrupt` when periods were skipped (the
plant was reset, the servo was off); a stream that restarts in motion waits 20 ms for the
platform model to settle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._validate import as_array, in_range, integer, positive
from ..exceptions import InputError, ParameterError
from ..params import PlantParams
from ..pose import Pose2D
from ..stage import Stage
from . import _friction_id_kernels as kern
from . import _friction_id_solve as kern_solve

#: default control period [s] (the servo design's)
DEFAULT_DT = 2.5e-4
#: default Stribeck candidates [m/s]: 25 µm/s to 1.6 mm/s, ×√2 apart (the nominal 0.1 mm/s on it)
DEFAULT_STRIBECK_GRID = tuple(float(v) for v in 1e-4 * 2.0 ** np.arange(-2.0, 4.5, 0.5))
#: prior standard deviation of ln v_s [-] (a factor 3)
STRIBECK_PRIOR_LOG_STD = math.log(3.0)
#: time after an interruption before windows count [s]: the platform model (started at rest)
#: and the platform have come together (the limb mode's decay time is 10-40 ms)
WARM_UP = 0.02
#: guess of a window's force noise before the data say [N], and its weight [windows]
NOISE_GUESS = 0.5
NOISE_GUESS_WEIGHT = 5.0


@dataclass(frozen=True, eq=False)
class FrictionEstimate:
    """The identified friction of the four carriages (U, V, W, X); arrays of shape (4,).

    Attributes:
        coulomb: F_c [N].
        static: F_s (breakaway, Stribeck peak) [N].
        viscous: σ [N·s/m].
        stribeck_velocity: v_s [m/s].
        offset: b, the constant force the balance cannot tell from friction (process wrench
            share J(JᵀJ)⁻¹w plus the closure offset s₀ n) [N].
        inertia_error: κ, relative error of the nominal inertia each carriage's balance uses
            [-] (an unknown payload, a heavier carriage).
        coulomb_std, static_std, viscous_std, stribeck_velocity_std, offset_std,
            inertia_error_std: posterior standard deviations, same units.
        noise_std: residual standard deviation of a window [N].
        windows: sliding windows used per carriage.
        breakaways: breakaways used per carriage.
        stribeck_weights: posterior weight of each Stribeck candidate, shape (4, K) [-].
    """

    coulomb: np.ndarray
    static: np.ndarray
    viscous: np.ndarray
    stribeck_velocity: np.ndarray
    offset: np.ndarray
    inertia_error: np.ndarray
    coulomb_std: np.ndarray
    static_std: np.ndarray
    viscous_std: np.ndarray
    stribeck_velocity_std: np.ndarray
    offset_std: np.ndarray
    inertia_error_std: np.ndarray
    noise_std: np.ndarray
    windows: np.ndarray
    breakaways: np.ndarray
    stribeck_weights: np.ndarray

    def friction(self, velocity: object) -> np.ndarray:
        """The identified friction force [N] at carriage velocities ``velocity`` [m/s].

        Args:
            velocity: shape (4,) or (N, 4), (U, V, W, X) per row.

        Returns:
            sign(v)(F_c + (F_s − F_c) exp(−(v/v_s)²)) + σ v, the same shape (0 at v = 0: a
            carriage at rest holds any force up to F_s).

        Raises:
            InputError: not a finite (4,) or (N, 4) array.
        """
        try:
            ndim = np.ndim(velocity)  # type: ignore[arg-type]
        except (TypeError, ValueError):
            ndim = 1  # as_array says what is wrong with it
        arr = as_array(velocity, "velocity", (None, 4) if ndim == 2 else (4,))
        shape = np.exp(-(arr / self.stribeck_velocity) ** 2)
        level = self.coulomb + (self.static - self.coulomb) * shape
        return np.sign(arr) * level + self.viscous * arr


class FrictionIdentifier:
    """Recursive per-carriage friction identification from applied forces and encoders.

    Args:
        stage: the nominal stage (its Jacobian and null vector).
        params: the nominal plant parameters: carriage mass, platform mass and inertia
            (payload included), limb stiffness and damping, encoder quantum, and the nominal
            friction (the prior); default :class:`PlantParams`.
        dt: control period [s].
        window: periods per averaging window N, 3 .. 64 (8: 2 ms at 4 kHz).
        min_counts: least encoder increment per period, the same sign throughout a window,
            for the window to count as sliding [counts], >= 1.
        stribeck_grid: candidate Stribeck velocities [m/s], 1 .. 16 increasing positive
            values; default :data:`DEFAULT_STRIBECK_GRID`.
        stuck_periods: still periods before a move counts as a breakaway, >= 4.
        confirm_periods: periods the carriage must keep moving the same way, >= 1.
        ramp_limit: largest change per period of the still force for a breakaway to count
            (the force at breakaway is then known to within it) [N], > 0.
        breakaway_weight: weight of a breakaway sample relative to a window [-], >= 0.
        forgetting: factor per window on the past data, in (0, 1] (1: a constant world).
        prior_scale: factor on every prior standard deviation [-], > 0.

    Raises:
        ParameterError: an argument of the wrong type or outside its range.
    """

    def __init__(self, stage: Stage, params: PlantParams | None = None,
                 dt: float = DEFAULT_DT, *, window: int = 8, min_counts: int = 2,
                 stribeck_grid: object = None, stuck_periods: int = 4,
                 confirm_periods: int = 2, ramp_limit: float = 1.0,
                 breakaway_weight: float = 0.0, forgetting: float = 1.0,
                 prior_scale: float = 1.0) -> None:
        if not isinstance(stage, Stage) or stage.n_limbs != 4:
            raise ParameterError(f"stage must be a 4-limb Stage, got {stage!r}", name="stage")
        params = PlantParams() if params is None else params
        if not isinstance(params, PlantParams):
            raise ParameterError(f"params must be PlantParams, got {type(params).__name__}",
                                 name="params")
        self.stage = stage
        self.params = params
        self.dt = in_range(dt, "dt", 0.0, 10e-3, lo_open=True)
        self.window = integer(window, "window", minimum=3, maximum=64)
        self.min_counts = integer(min_counts, "min_counts", minimum=1)
        grid = DEFAULT_STRIBECK_GRID if stribeck_grid is None else stribeck_grid
        try:
            g = as_array(grid, "stribeck_grid", (None,))
        except InputError as err:
            raise ParameterError(str(err), name="stribeck_grid") from None
        if g.size > 16 or np.any(g <= 0.0) or np.any(np.diff(g) <= 0.0):
            raise ParameterError("stribeck_grid must be 1 to 16 increasing positive "
                                 f"velocities [m/s], got {g!r}", name="stribeck_grid")
        self.stribeck_grid = g.copy()
        self.stuck_periods = integer(stuck_periods, "stuck_periods", minimum=4)
        self.confirm_periods = integer(confirm_periods, "confirm_periods", minimum=1)
        self.ramp_limit = positive(ramp_limit, "ramp_limit")
        self.breakaway_weight = positive(breakaway_weight, "breakaway_weight", allow_zero=True)
        self.forgetting = in_range(forgetting, "forgetting", 0.0, 1.0, lo_open=True)
        self.prior_scale = positive(prior_scale, "prior_scale")
        if params.encoder_resolution <= 0.0:
            raise ParameterError("params.encoder_resolution must be > 0 (the sliding test "
                                 "counts encoder increments)", name="params")
        self._k = int(g.size)
        self._cfg = self._config()
        self._prior_info, self._prior_mean, self._log_vs_prior = self._prior()
        self._st = np.zeros(kern.state_size(self._k))
        self._estimate: FrictionEstimate | None = None
        self.reset()
        # compile (or load) the kernels before the first real step
        probe = self._st.copy()
        kern.update(np.zeros(4), np.zeros(4), self._cfg, probe)
        self._solve()
        self._estimate = None

    # -- set-up -----------------------------------------------------------------------------
    def _config(self) -> np.ndarray:
        p, k = self.params, self._k
        off = kern.cfg_offsets(k, self.window)
        cfg = np.zeros(off["END"])
        d_limb = 2.0 * p.limb_damping_ratio * math.sqrt(p.limb_stiffness * p.carriage_mass)
        cfg[kern.C_DT] = self.dt
        cfg[kern.C_MC] = p.carriage_mass
        cfg[kern.C_K] = p.limb_stiffness
        cfg[kern.C_D] = d_limb
        cfg[kern.C_WARM] = WARM_UP / self.dt
        cfg[kern.C_RES] = p.encoder_resolution
        cfg[kern.C_MIN_COUNTS] = self.min_counts
        cfg[kern.C_WINDOW] = self.window
        cfg[kern.C_STUCK] = self.stuck_periods
        cfg[kern.C_RAMP] = self.ramp_limit
        cfg[kern.C_K_GRID] = k
        cfg[kern.C_BREAK_W] = self.breakaway_weight
        cfg[kern.C_FORGET] = self.forgetting
        cfg[kern.C_CONFIRM] = self.confirm_periods
        cfg[kern.C_GRID:kern.C_GRID + k] = self.stribeck_grid
        # triangular weights over the window, summing to 1
        w = 1.0 - np.abs((np.arange(self.window) + 0.5) / self.window * 2.0 - 1.0)
        cfg[off["W"]:off["W"] + self.window] = w / w.sum()
        # the platform on its limbs at home: M_p p̈ = K (p_FK − p) + D (ṗ_FK − ṗ)
        jac = self.stage.jacobian(Pose2D())  # (4, 3)
        jtj = jac.T @ jac
        stiff, damp = p.limb_stiffness * jtj, d_limb * jtj  # (3, 3)
        m_inv = np.diag(1.0 / np.array([p.platform_mass, p.platform_mass, p.inertia]))
        phi, g0, g1 = _exact_step(m_inv @ stiff, m_inv @ damp, self.dt)
        for name, value in (("PHI", phi), ("G0", g0), ("G1", g1), ("KT", stiff),
                            ("DT", damp), ("PFK", np.linalg.pinv(jac)),
                            ("JTP", jac @ np.linalg.inv(jtj)),
                            ("N0", self.stage.internal_mode(Pose2D()))):
            flat = np.ascontiguousarray(value, dtype=float).ravel()
            cfg[off[name]:off[name] + flat.size] = flat
        return cfg

    def _prior(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Prior information (5, 5) [1/θ²], means (4, 5) and log weights of the grid (K,)."""
        p, c = self.params, self.prior_scale
        f_c, d_s = p.friction_coulomb, p.friction_static - p.friction_coulomb
        sd = c * np.array([2.0 * max(f_c, 1.0),  # F_c [N]
                           3.0 * max(d_s, 1.0),  # F_s − F_c [N]
                           2.0 * max(p.friction_viscous, 10.0),  # σ [N s/m]
                           1e3,  # b [N]
                           0.5])  # κ [-]
        info = np.diag(1.0 / sd ** 2)
        # F_s − F_c in the nominal ratio to F_c, to half of F_c: guides whose F_c and F_s
        # each spread by ±30 % have F_s/F_c within about ×0.55–×1.9 of the nominal ratio
        ratio = d_s / f_c if f_c > 0.0 else 0.0
        g = np.array([-ratio, 1.0, 0.0, 0.0, 0.0])
        info += np.outer(g, g) / (c * 0.5 * max(f_c, d_s, 1.0)) ** 2
        mean = np.tile([f_c, d_s, p.friction_viscous, 0.0, 0.0], (4, 1))
        lv = np.log(self.stribeck_grid / max(p.stribeck_velocity, 1e-12))
        log_prior = -0.5 * (lv / (c * STRIBECK_PRIOR_LOG_STD)) ** 2
        return np.ascontiguousarray(info), np.ascontiguousarray(mean), log_prior

    # -- per step ---------------------------------------------------------------------------
    def update(self, u: object, q: object) -> None:
        """Take one control period.

        Args:
            u: motor forces that acted during the period (U, V, W, X) [N], shape (4,): after
                saturation, with the drive's delay (the command of ``delay`` periods before),
                0 on an unpowered axis.
            q: encoder readings at the end of that period [m], shape (4,).

        Raises:
            InputError: ``u`` or ``q`` not a finite (4,) array (nothing is changed).
        """
        if not (isinstance(u, np.ndarray) and u.dtype == np.float64 and u.shape == (4,)):
            u = as_array(u, "u", (4,))
        if not (isinstance(q, np.ndarray) and q.dtype == np.float64 and q.shape == (4,)):
            q = as_array(q, "q", (4,))
        code = kern.update(u, q, self._cfg, self._st)
        if code > 0:
            self._estimate = None
        elif code < 0:
            bad = "u" if not np.all(np.isfinite(u)) else "q"
            raise InputError(f"{bad} must be finite, got {u if bad == 'u' else q!r}",
                             name=bad)

    def interrupt(self) -> None:
        """A gap in the stream: the next :meth:`update` does not follow the last one.

        The history and the open window are dropped; what was learned stays.
        """
        kern.interrupt(self._st, self._k)

    def reset(self) -> None:
        """Forget everything learned: back to the prior (the nominal friction)."""
        self._st[:] = 0.0
        kern.interrupt(self._st, self._k)
        self._estimate = None

    def release_offset(self) -> None:
        """Let the offset b be learned afresh (a process force changed, the stage was re-fixtured).

        What the past data said about the friction *given some constant offset* is kept.
        """
        kern_solve.release_offset(self._st, self._k)
        self._estimate = None

    # -- results ----------------------------------------------------------------------------
    @property
    def samples(self) -> np.ndarray:
        """Sliding windows used so far per carriage, shape (4,) int."""
        return self._st[kern.S_NSAMP:kern.S_NSAMP + 4].astype(int)

    @property
    def estimate(self) -> FrictionEstimate:
        """The current estimate (solved when new data arrived since the last call)."""
        if self._estimate is None:
            self._estimate = self._solve()
        return self._estimate

    def friction(self, velocity: object) -> np.ndarray:
        """:meth:`FrictionEstimate.friction` of the current estimate [N]."""
        return self.estimate.friction(velocity)

    def internal_force(self, q: object) -> tuple[float, float]:
        """The internal force nᵀf [N] the encoders ``q`` (4,) [m] imply, and its std [N].

        k nᵀq − nᵀb̂ with the identified offset (at rest, ignoring the limb damping); the std
        is that of nᵀb̂ plus the closure's quantisation, k·res·‖n‖/√12 per count summed over
        four encoders.
        """
        q = as_array(q, "q", (4,))
        est = self.estimate
        n = self.stage.internal_mode(self.stage.forward(q))  # (4,)
        k = self.params.limb_stiffness
        value = float(k * n @ q - n @ est.offset)
        quant = k * self.params.encoder_resolution * math.sqrt(float(n @ n) / 12.0)
        std = math.sqrt(float((n ** 2) @ est.offset_std ** 2) + quant ** 2)
        return value, std

    def _solve(self) -> FrictionEstimate:
        k = self._k
        theta = np.empty((4, k, 5))
        cov = np.empty((4, k, 5, 5))
        logev = np.empty((4, k))
        sigma2 = np.empty(4)
        kern_solve.solve(self._st, k, self._prior_info, self._prior_mean, NOISE_GUESS,
                   NOISE_GUESS_WEIGHT, self._log_vs_prior, theta, cov, logev, sigma2)
        w = np.exp(logev - logev.max(axis=1, keepdims=True))
        w /= w.sum(axis=1, keepdims=True)  # (4, K)
        mean = np.einsum("ik,ikp->ip", w, theta)
        dev = theta - mean[:, None, :]
        var = np.einsum("ik,ikpq->ipq", w, cov + dev[..., :, None] * dev[..., None, :])
        lv = np.log(self.stribeck_grid)
        lv_mean = w @ lv
        lv_var = np.einsum("ik,ik->i", w, (lv[None, :] - lv_mean[:, None]) ** 2)
        if k > 1:  # the grid resolves ln v_s to its spacing at best (uniform within a cell)
            lv_var += float(np.mean(np.diff(lv))) ** 2 / 12.0
        vs = np.exp(lv_mean)
        d = np.sqrt(np.maximum(np.einsum("ipp->ip", var), 0.0))
        static_var = var[:, 0, 0] + var[:, 1, 1] + 2.0 * var[:, 0, 1]

        def ro(a: np.ndarray) -> np.ndarray:
            a = np.array(a)
            a.setflags(write=False)
            return a

        st = self._st
        return FrictionEstimate(
            coulomb=ro(mean[:, 0]), static=ro(mean[:, 0] + mean[:, 1]), viscous=ro(mean[:, 2]),
            stribeck_velocity=ro(vs), offset=ro(mean[:, 3]), inertia_error=ro(mean[:, 4]),
            coulomb_std=ro(d[:, 0]), static_std=ro(np.sqrt(np.maximum(static_var, 0.0))),
            viscous_std=ro(d[:, 2]), stribeck_velocity_std=ro(vs * np.sqrt(lv_var)),
            offset_std=ro(d[:, 3]), inertia_error_std=ro(d[:, 4]),
            noise_std=ro(np.sqrt(sigma2)),
            windows=ro(st[kern.S_NSAMP:kern.S_NSAMP + 4].astype(int)),
            breakaways=ro(st[kern.S_NBREAK:kern.S_NBREAK + 4].astype(int)),
            stribeck_weights=ro(w))


def _exact_step(stiff: np.ndarray, damp: np.ndarray, dt: float
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact one-period step of p̈ = S (r − p) + C (ṙ − ṗ) with r linear between samples.

    Args:
        stiff: S = M⁻¹K (3, 3) [1/s²].
        damp: C = M⁻¹D (3, 3) [1/s].
        dt: period [s].

    Returns:
        (Φ (6, 6), G0 (6, 3), G1 (6, 3)) with z_{k+1} = Φ z_k + G0 r_k + G1 r_{k+1},
        z = (p, ṗ).
    """
    from scipy.linalg import expm

    a = np.zeros((6, 6))
    a[:3, 3:] = np.eye(3)
    a[3:, :3], a[3:, 3:] = -stiff, -damp
    b = np.zeros((6, 6))  # input (r, ṙ)
    b[3:, :3], b[3:, 3:] = stiff, damp
    # input v(τ) = v0 + v1 τ: augmented state (z, v, v1)
    big = np.zeros((18, 18))
    big[:6, :6], big[:6, 6:12], big[6:12, 12:] = a, b, np.eye(6)
    e = expm(big * dt)
    phi, gv, gw = e[:6, :6], e[:6, 6:12], e[:6, 12:]
    # r(τ) = r_k + (r_{k+1} − r_k) τ/dt: v0 = (r_k, slope), v1 = (slope, 0), slope = Δr/dt
    sel_r = np.vstack([np.eye(3), np.zeros((3, 3))])  # (6, 3): v's position part
    sel_s = np.vstack([np.zeros((3, 3)), np.eye(3)])  # v's velocity part
    g1 = (gv @ sel_s + gw @ sel_r) / dt
    g0 = gv @ sel_r - g1
    return phi, g0, g1


__all__ = ["DEFAULT_STRIBECK_GRID", "FrictionEstimate", "FrictionIdentifier"]
