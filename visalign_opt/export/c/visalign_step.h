/*
 * visalign_step.h -- one control step of the redundant-actuation stage controller, in C99.
 *
 * Two kinds of controller (params.kind): the redundant QP controller (VA_KIND_QP, below) and
 * the joint-PID baselines (VA_KIND_JOINT_PID: the paper's three joint PIDs on U, V, W, or four
 * on every joint): designed joint servos (the same law as the QP's task servo) tracking the
 * reference's joints, the same dither phase machine with the dither in phase on every
 * powered joint and the settle judging the joint errors averaged over one dither period, the
 * forces clipped to the drives' limits; no FK, no allocation.
 *
 * The QP controller: least-squares FK of the four encoders, the task-space servo law (observer
 * with the computation delay, PID with a managed integrator, filter at the limb mode), the
 * wrench through the task inertia with friction feed-forward, the internal-force dither and
 * relief phase machine, and the per-step allocation QP (4 motor forces; force bounds, stroke
 * rows) solved by a Goldfarb-Idnani dual active set with fixed iteration bounds, with the
 * safe command (exact, braking, zero) when no verified solution exists.  With a failed
 * drive (failed: its force bounds are [0, 0]) the same QP runs the stage on three, and the
 * dither rotates the platform instead (the settle then judges the pose averaged over one
 * dither period of dither_period control periods).
 *
 * Real-time rules: no heap (the caller owns one va_ctx, e.g. a static), no system calls,
 * every loop has a fixed bound, only <math.h>.  The numbers of one controller set-up (the
 * machine model, the servo design, the allocation, the period and delay, the drives) are a
 * va_params block handed to va_init and copied into the context: one build of this code
 * serves every set-up.  An export's visalign_params.c holds its set-up's block,
 * va_default_params, written by the exporter from the Python objects; visalign_config.h holds
 * only the layouts and buffer sizes the code is shaped by.
 *
 * Units: SI throughout.  Time t [s] (any origin, increasing by one period per call),
 * encoders (U, V, W, X) [m], poses (x [m], y [m], phi [rad]), forces [N].
 *
 * Cyclic use, once per period dt (params.dt):
 *     static va_ctx ctx;                     -- once
 *     va_init(&ctx, &va_default_params);     -- once (or any filled va_params)
 *     va_reset_line(&ctx, t, enc, &line, -1.0, -1);   -- at the start of each move
 *     code = va_step(&ctx, t, enc, forces);  -- every period: forces act from the next
 *                                               period on (params.delay periods of delay)
 *     va_finished_at(&ctx, t)                -- move over, settled, at rest (t: the period
 *                                               about to start)
 */
#ifndef VISALIGN_STEP_H
#define VISALIGN_STEP_H

#include "visalign_config.h"

#ifdef __cplusplus
extern "C" {
#endif

/* -- return codes of va_step ------------------------------------------------------------- */
/* phases (the controller runs; forces_out holds the command) */
#define VA_PHASE_IDLE 0   /* never returned by va_step */
#define VA_PHASE_MOVE 1   /* the reference runs */
#define VA_PHASE_SETTLE 2 /* reference over; dither on; waiting for the measured error (also
                             a trim: after the relief proper left the pose beyond
                             p.trim_error, up to p.trims times) */
#define VA_PHASE_RELIEF 3 /* the dither decays (the relief proper in a hold with relief) */
#define VA_PHASE_DONE 4   /* dither off; the servo holds */
/* faults (the safe stop: forces_out is zero, now and at every step until the next reset) */
#define VA_FAULT_ENCODER_NONFINITE 16 /* an encoder reading is NaN or infinite */
#define VA_FAULT_TIME_NONFINITE 17    /* t is NaN or infinite */
#define VA_FAULT_ENCODER_RANGE 18     /* a reading beyond the stroke and its end stops */
#define VA_FAULT_ENCODER_CLOSURE 19   /* closure residual |n'q| beyond closure_limit
                                         (a slipped or broken encoder) */
#define VA_FAULT_KINEMATICS 20        /* readings that imply no real platform rotation
                                         (the QP, which positions by the FK) */
/* usage errors (nothing computed; forces_out is zero) */
#define VA_ERROR_NOT_RESET 32  /* va_step before any reset */
#define VA_ERROR_ARGUMENT 33   /* a reset with a NaN, a bad law, too many segments or
                                  readings that imply no real platform rotation; va_init
                                  with params the code was not built for */
#define VA_ERROR_STROKE 34     /* a reference that ends beyond usable_stroke */

/* -- the set-up's numbers ----------------------------------------------------------------- */
/* SI units as marked; flags are 0 or 1.  Filled by the exporter (va_default_params of an
 * export's visalign_params.c) or, from Python, by visalign_opt.export.CompiledController,
 * both from the one field list of visalign_opt/export/params.py.  va_init refuses a block
 * whose kind, joint_axes (a joint PID: 1..4), delay, dither_period (1..VA_MAX_DITHER_PERIOD),
 * dt, paper_h or flags are out of range.  The members a kind does not read are zero. */
/* @VA_PARAMS@ */

/* the set-up an export was written for (its visalign_params.c) */
extern const va_params va_default_params;

/* -- the time law of a line reference ---------------------------------------------------- */
#define VA_LAW_QUINTIC 0 /* s = 10 tau^3 - 15 tau^4 + 6 tau^5, tau = t / duration */
#define VA_LAW_JERK 1    /* piecewise-constant jerk on n_segments equal segments */
#define VA_MAX_SEGMENTS 1000

/* A rest-to-rest move along the straight joint line q0 -> q1 with one scalar time law s(t)
 * (the planner's Trajectory).  The pose follows z = (x, y, c) linearly, c(phi) =
 * h (cos phi + sin phi - 1) / 2. */
typedef struct {
    double start[3];    /* start pose (x [m], y [m], phi [rad]) */
    double goal[3];     /* goal pose, same units */
    double q0[4];       /* joints at the start [m] */
    double q1[4];       /* joints at the goal [m] */
    int law;            /* VA_LAW_QUINTIC or VA_LAW_JERK */
    double duration;    /* T [s] (>= 0; 0: a step at t = 0) */
    int n_segments;     /* VA_LAW_JERK: N (1..VA_MAX_SEGMENTS) */
    const double *nodes; /* VA_LAW_JERK: (s, s', s'') at the N + 1 nodes, row-major (N+1, 3),
                            in the scaled time tau in [0, 1]; copied at reset */
    const double *jerk;  /* VA_LAW_JERK: s''' per segment (N,), scaled time; copied */
} va_line;

/* The controller's state: allocate one (static storage is fine); fields are read-only for
 * the caller (phase, fault, at_rest, the last allocation's flags). */
typedef struct {
    va_params p; /* the set-up's numbers (a copy of va_init's) */
    /* reference */
    int have_reference, ref_kind; /* ref_kind 0: hold, 1: line */
    double ref_start[3], ref_goal[3], ref_q0[4], ref_q1[4], ref_dq[4], ref_z0[3], ref_dz[3];
    int ref_law, ref_n;
    double ref_duration;
    double ref_nodes[3 * (VA_MAX_SEGMENTS + 1)], ref_jerk[VA_MAX_SEGMENTS];
    /* move bookkeeping */
    double t0, t_last, tolerance, rest_since; /* the move's start, the last step's time [s] */
    int relieve, at_rest, started, after_move, learned;
    int fault; /* 0 or a VA_FAULT_* code */
    double goal[3];
    /* estimation and servo */
    double pose[3], wrench[3], qd[4];
    double enc_prev[4], vel_filt[4], rest_anchor[4];
    double servo[4][VA_N_STATE]; /* per servo axis: x, y, phi (QP) or the joints (PID) */
    double int_base[3];
    double internal_command; /* the internal-force target of the last step [N] */
    double err_max; /* a joint PID: the largest judged joint error of the last step [m] */
    /* relief phase machine; the samples the settle judges over one dither period (the QP
       with a failed drive: the poses; a joint PID: its joint errors) */
    int phase, within_set, relief_enabled;
    int trims, trimming;      /* trims in this move; a trim's settle or decay runs */
    double dither_t0, trim_t0; /* the settling dither's phase origin [s]; the trim's start [s] */
    double peak_cur, peak_prev; /* the settle's peak error in this block and the last [m] */
    int peak_n;                 /* samples in this block (of p.trim_spread_periods) */
    int mean_count, mean_next; /* samples stored (at most p.dither_period), next slot */
    double mean_buf[VA_MAX_DITHER_PERIOD][4];
    double within_since, decay_t0, decay, decay_f, decay_from, decay_sign;
    /* allocation */
    double H[4][4], c[4], G[4][4], bl[8], bu[8], jac[4][3], n[4], hinv[4][4];
    int hinv_stale;
    double u_prev[4], u[4];
    int have_allocation, alloc_found, alloc_limited, alloc_safe_stage;
} va_ctx;

/* Once, before anything else: the controller of the set-up params (copied; no move, no
 * fault).  Returns 0, or VA_ERROR_ARGUMENT for params out of range (ctx untouched then). */
int va_init(va_ctx *ctx, const va_params *params);

/* Start a move at time t [s] from the readings enc [m] (bumpless: the servo's integrators,
 * filter and last command carry over; the observer restarts at the measured pose).
 * settle_tolerance [m]: the move counts settled within this error (never tighter than
 * params.settle_tolerance; negative or NaN: that).  relief: 1 the move ends with the relief
 * proper (the hold after alignment), 0 not, -1 the set-up's default (params.relief).
 * Returns 0, VA_ERROR_ARGUMENT or VA_ERROR_STROKE (nothing changed then). */
int va_reset_hold(va_ctx *ctx, double t, const double enc[4], const double pose[3],
                  double settle_tolerance, int relief);
int va_reset_line(va_ctx *ctx, double t, const double enc[4], const va_line *line,
                  double settle_tolerance, int relief);

/* One control period: the motor forces (U, V, W, X) [N] for the readings enc [m] taken at t
 * [s].  Returns the phase (VA_PHASE_*), a fault (VA_FAULT_*: forces zero until the next
 * reset) or VA_ERROR_NOT_RESET. */
int va_step(va_ctx *ctx, double t, const double enc[4], double forces_out[4]);

/* The move is over, settled, the dither decayed and the encoders at rest (1) or not (0), at
 * the time t [s] of the period about to start (before its va_step).  A joint PID's move also
 * counts finished once its settle budget past the reference's end has run out (the QP's does
 * not depend on t).  va_finished: the same at the last step's time. */
int va_finished_at(const va_ctx *ctx, double t);
int va_finished(const va_ctx *ctx);

/* For bindings from other languages (the fields above, read through functions). */
unsigned long va_ctx_size(void);          /* sizeof(va_ctx) [bytes] */
unsigned long va_params_size(void);       /* sizeof(va_params) [bytes] */
int va_phase(const va_ctx *ctx);          /* VA_PHASE_* */
int va_fault(const va_ctx *ctx);          /* 0 or VA_FAULT_* */
int va_dither_enabled(const va_ctx *ctx); /* the dither runs in this move (1; off in a
                                             hold with relief where it would move the
                                             platform) or not (0) */
/* The last step's allocation: found (1: a verified QP solution, 0: the safe command was
 * applied), limited (a bound or row active), the internal-force target [N]; a joint PID has
 * none (0, 0, 0). */
void va_last_allocation(const va_ctx *ctx, int *found, int *limited, double *internal_target);

#ifdef __cplusplus
}
#endif

#endif /* VISALIGN_STEP_H */
