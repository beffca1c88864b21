"""The settle's and the hold's rules: when the integral learns, what it keeps, when to trim.

Numbers of :class:`~visalign_opt.control.RedundantQPController`, each with the measurement
that set it (the C step reads them too, :mod:`visalign_opt.export.config`).
"""

#: in the relief proper the loop acts only beyond this measured error [m]: a trade between
#: the internal force the relief leaves (the servo's small wrench biases where each carriage
#: slips) and the platform's drift during it; on 200 random worlds 0.1 µm left 2.7 N at p90
#: (drift 0.21 µm at p90), 0.3 µm 1.3 N (0.20 µm), no loop at all 1.1 N (0.68 µm)
RELIEF_DEADBAND = 3e-7

#: time constant of the integral's bleed once the move is over [s]: the integral held what
#: the friction feed-forward missed of the kinetic friction, and the dither removes that
#: friction within a period, so the integral goes with it (a slower bleed pushes the platform
#: past the goal: 30 random first moves converged 26 ms after the reference at 5 ms, 13 ms
#: at 0.5 ms)
INTEGRAL_BLEED = 5e-4
#: how long after the move the integral may learn again [s]: an error beyond
#: INTEGRAL_LEARN_ERROR that lasts this long is a steady force (a process force on the
#: platform), which the integral then takes up while the dither averages the friction out;
#: earlier, the approach itself would wind it up and push the platform past the goal (a 1 µm
#: step: 150 nm over). Steps settle within 13-24 ms at friction ×0.5-×1
#: (benchmarks/servo_steps.py)
INTEGRAL_LEARN_AFTER = 20e-3
#: the error beyond which the settle learns a steady force [m]: 1.5 counts. Besides process
#: forces, a steady force arises from the dither itself on guides whose friction differs
#: between directions (±10 %): a symmetric dither then pushes each carriage more one way, and
#: the four pushes leave a twist (5-8 µrad) that the position loop alone holds several counts
#: off. Learning beyond 10 counts (1 µm, the former value) left that twist: on 200
#: commissioned perturbed worlds of the friction family the true residual after the hold was
#: in tolerance in 68.5 % (Karnopp-Stribeck 50 %, LuGre 88 %); at 3 counts with a learned
#: force kept from 0.1 N and released for the hold (below), 89.3 % of 1000 (78.7 %, 99.2 %),
#: and on the plain perturbed worlds 99.5 % of 1000 (99.4 % before). At 3 counts, a twist of
#: two to three counts stayed unlearned and 71 % of the family's first settles ran to
#: ``settle_max`` (100 ms); at 1.5 counts (with the 12 ms decay) 26 % do, and the settle's
#: median fell from 117 to 70 ms (150 family worlds). On 1000: true residual in tolerance
#: after the hold 99.5 → 99.8 %, one move 90.8 → 92.9 %, tact p50 0.310 → 0.276 s
INTEGRAL_LEARN_ERROR = 1.5e-7
#: a learned force smaller than this is released after the settle like the move's [N]: what a
#: friction-slowed settle learns near the learning threshold is a few tens of mN; a dither's
#: twist on asymmetric guides is 0.1-1 N and must be kept (released at 1 N, the former value,
#: the settle released and relearned it in turn and ended at the twist)
STEADY_FORCE_MIN = 0.1
#: a learned force below this lasts for the move it was learned in [N]; the next move (the
#: hold after alignment) starts from the steady force learned before. What a settle learns on
#: friction ×1.5-2 of the model, or from the dither's twist, helps that settle land; carried
#: into the hold, the relief's sweep pushed the platform with it (on 1000 commissioned
#: perturbed worlds 32 ended 5-9 µrad off after the hold; released, 27 of those land and the
#: friction family is unchanged: 89.4 % and 89.3 % of 1000 in tolerance)
MOVE_FORCE_MAX = 1.0

#: after the relief proper, a measured pose error beyond this is trimmed [m] (three counts,
#: 2 µrad at the corner: with the look's 2 µrad guard band the rotation stays within 5 µrad).
#: On stick-slip guides whose carriages differ (±30 %) the sweep's carriages break away one
#: after another, and its last slips leave the platform where they dragged it (up to 8 µrad,
#: seen by the encoders as on the true pose); the position loop alone cannot move stuck
#: carriages. The trim settles again (dither on: the servo positions the platform on kinetic
#: friction, its integral learning through the slow decay that follows), with no second
#: sweep. On 120 commissioned perturbed worlds of the friction family the true residual after
#: the hold went from 90.8 % to 100 % in tolerance (rotation p99 from 8.1 to 4.0 µrad),
#: the internal force after it at p90 from 1.69 to 1.36 N
TRIM_ERROR = 3e-7
#: in a trim's decay the integral learns beyond this error [m]: one count (learning beyond
#: the settle's three, the decay let the platform drift up to 2 µrad: rotation p99 4.8 µrad
#: on the same worlds, 4.0 µrad at one count)
TRIM_LEARN_ERROR = 1e-7

#: a trim runs only if the settle before it held the measured error within this [m] over its
#: last TRIM_SPREAD_BLOCK to twice that: a loop that cannot hold the platform closer while
#: the carriages slide (a process ripple: 2 N at 50 Hz swings it ±1.25 µm through the
#: settle) leaves it wherever the disturbance has it when they stick, up to the look's 1 µm
#: tolerance and beyond. On 40 commissioned perturbed worlds of the friction family the
#: settle's peak error over its last 20 ms was at most 0.55 µm; with the 2 N ripple, trims
#: put 3 of 6 worlds out of tolerance (1.1-1.9 µm) that without them were in it
TRIM_SETTLE_SPREAD = 1e-6
#: the block of that peak [s] (see relief.RecentPeak)
TRIM_SPREAD_BLOCK = 10e-3

__all__ = ["INTEGRAL_BLEED", "INTEGRAL_LEARN_AFTER", "INTEGRAL_LEARN_ERROR", "MOVE_FORCE_MAX",
           "RELIEF_DEADBAND", "STEADY_FORCE_MIN", "TRIM_ERROR", "TRIM_LEARN_ERROR",
           "TRIM_SETTLE_SPREAD", "TRIM_SPREAD_BLOCK"]
