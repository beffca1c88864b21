/*
 * visalign_step.c -- the controller step (see visalign_step.h).  A line-by-line port of the
 * Python reference: control/controllers/redundant_qp.py (the step and its task kernel),
 * controllers/joint_pid.py (the joint PIDs' step, kind VA_KIND_JOINT_PID),
 * controllers/relief.py (the phase machine), controllers/base.py (the encoder checks, the rest
 * detector),
 * servo/law.py (servo_step), allocation/_kernels.py (fill, row check, verification),
 * allocation/active_set.py (gi_kernel), allocation/_safe_kernel.py (the safe command),
 * stage/_kernels.py (paper FK, Jacobian, internal mode, task inertia), trajectory/laws.py
 * and trajectory/trajectory.py (the reference).  Every number of the set-up is in the
 * context's va_params (P below: ctx->p, copied at va_init), written from the Python objects;
 * the tolerances written here are the solver's own numerical guards, as in the Python
 * kernels.  Only the layouts and buffer sizes of visalign_config.h are compiled in.
 */
#include <math.h>

#include "visalign_step.h"

#define VA_PI 3.14159265358979323846
#define VA_INF HUGE_VAL

/* return codes of gi_kernel */
#define GI_OPTIMAL 1
#define GI_INFEASIBLE (-1)
#define GI_NO_PROGRESS (-2)
#define GI_MAX_ADD 64  /* constraint additions per solve */
#define GI_MAX_DROP 16 /* drops per addition */
/* safe command stages */
#define SAFE_EXACT 0
#define SAFE_BRAKING 1
#define SAFE_ZERO 2
/* fill verdict bits */
#define CHANGED_H 1
#define CHANGED_G 2
#define REJECT_NONFINITE 8
#define REJECT_CONTRADICTORY 16
#define REJECT_UNREACHABLE 32
#define REJECTED (REJECT_NONFINITE | REJECT_CONTRADICTORY | REJECT_UNREACHABLE)

static double dmin(double a, double b) { return a < b ? a : b; }
static double dmax(double a, double b) { return a > b ? a : b; }
static int finite_(double x) { return fabs(x) < VA_INF; }
static double learned_force(const va_ctx *c);

/* x ** 2 as the Python reference computes it: the C library's pow, which may differ from
 * x * x in the last bit (a compiler rewrites pow(x, 2.0) with a constant 2.0 as x * x, hence
 * the exponent read through a volatile). */
static double py_square(double x)
{
    static volatile const double two = 2.0;
    return pow(x, two);
}

/* ---- reference ----------------------------------------------------------------------- */
typedef struct {
    double pose[3], vel[3], acc[3], q[4], qd[4], qdd[4];
} ref_sample;

static void law_eval(const va_ctx *c, double t, double *s, double *sd, double *sdd)
{
    double T = c->ref_duration;
    if (c->ref_law == VA_LAW_QUINTIC) {
        double tau;
        if (T == 0.0) {
            *s = t >= 0.0 ? 1.0 : 0.0;
            *sd = *sdd = 0.0;
            return;
        }
        tau = dmin(dmax(t / T, 0.0), 1.0);
        *s = pow(tau, 3.0) * (10.0 + tau * (-15.0 + 6.0 * tau));
        *sd = 30.0 * py_square(tau) * py_square(1.0 - tau) / T;
        *sdd = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau) / py_square(T);
    } else {
        int n = c->ref_n, k;
        double tau, h, s0, s1, s2, j;
        if (t <= 0.0) {
            *s = *sd = *sdd = 0.0;
            return;
        }
        if (t >= T) {
            *s = 1.0;
            *sd = *sdd = 0.0;
            return;
        }
        tau = t / T;
        k = (int)(tau * n);
        if (k > n - 1) k = n - 1;
        h = tau - (double)k / (double)n;
        s0 = c->ref_nodes[3 * k];
        s1 = c->ref_nodes[3 * k + 1];
        s2 = c->ref_nodes[3 * k + 2];
        j = c->ref_jerk[k];
        *s = s0 + h * (s1 + h * (s2 / 2.0 + h * j / 6.0));
        *sd = (s1 + h * (s2 + h * j / 2.0)) / T;
        *sdd = (s2 + h * j) / py_square(T);
    }
}

static void ref_at(const va_ctx *c, double t, ref_sample *r)
{
    const va_params *P = &c->p;
    int i;
    double s, sd, sdd, cc, phi, a, phid, h = P->paper_h;
    for (i = 0; i < 3; i++) r->vel[i] = r->acc[i] = 0.0;
    for (i = 0; i < 4; i++) r->qd[i] = r->qdd[i] = 0.0;
    if (c->ref_kind == 0 || t >= c->ref_duration) {
        for (i = 0; i < 3; i++) r->pose[i] = c->ref_goal[i];
        for (i = 0; i < 4; i++) r->q[i] = c->ref_q1[i];
        return;
    }
    if (t <= 0.0) {
        for (i = 0; i < 3; i++) r->pose[i] = c->ref_start[i];
        for (i = 0; i < 4; i++) r->q[i] = c->ref_q0[i];
        return;
    }
    law_eval(c, t, &s, &sd, &sdd);
    cc = c->ref_z0[2] + s * c->ref_dz[2];
    phi = asin((1.0 + 2.0 * cc / h) / sqrt(2.0)) - VA_PI / 4.0;
    a = 0.5 * h * (cos(phi) - sin(phi));
    phid = sd * c->ref_dz[2] / a;
    r->pose[0] = c->ref_z0[0] + s * c->ref_dz[0];
    r->pose[1] = c->ref_z0[1] + s * c->ref_dz[1];
    r->pose[2] = phi;
    r->vel[0] = sd * c->ref_dz[0];
    r->vel[1] = sd * c->ref_dz[1];
    r->vel[2] = phid;
    r->acc[0] = sdd * c->ref_dz[0];
    r->acc[1] = sdd * c->ref_dz[1];
    r->acc[2] = (sdd * c->ref_dz[2] + 0.5 * h * (sin(phi) + cos(phi)) * py_square(phid)) / a;
    for (i = 0; i < 4; i++) {
        r->q[i] = c->ref_q0[i] + s * c->ref_dq[i];
        r->qd[i] = sd * c->ref_dq[i];
        r->qdd[i] = sdd * c->ref_dq[i];
    }
}

/* ---- stage kinematics (stage/_kernels.py) -------------------------------------------- */
static int paper_forward(const va_params *P, const double q[4], double out[3])
{
    double cc, arg;
    out[0] = 0.5 * (q[0] - q[2]);
    out[1] = 0.5 * (q[1] - q[3]);
    cc = 0.25 * (q[0] + q[1] + q[2] + q[3]);
    arg = (1.0 + 2.0 * cc / P->paper_h) / sqrt(2.0);
    if (!(-1.0 <= arg && arg <= 1.0)) {
        out[2] = NAN;
        return 1;
    }
    out[2] = asin(arg) - VA_PI / 4.0;
    return 0;
}

static double jacobian_phi(const va_params *P, int i, double c, double s)
{
    return c * P->ik_coef[i][VA_IK_BETA] - s * P->ik_coef[i][VA_IK_ALPHA];
}

static void jacobian(const va_params *P, double c, double s, double jac[4][3])
{
    int i;
    for (i = 0; i < 4; i++) {
        jac[i][0] = P->ik_coef[i][VA_IK_AX];
        jac[i][1] = P->ik_coef[i][VA_IK_AY];
        jac[i][2] = jacobian_phi(P, i, c, s);
    }
}

static void null_vector(double jac[4][3], double out[4])
{
    int i;
    double norm, sign = 1.0, scale;
    for (i = 0; i < 4; i++) {
        int r0 = i == 0 ? 1 : 0, r1 = i <= 1 ? 2 : 1, r2 = i <= 2 ? 3 : 2;
        double a0 = jac[r0][0], a1 = jac[r0][1], a2 = jac[r0][2];
        double b0 = jac[r1][0], b1 = jac[r1][1], b2 = jac[r1][2];
        double c0 = jac[r2][0], c1 = jac[r2][1], c2 = jac[r2][2];
        double det = (a0 * (b1 * c2 - b2 * c1) - a1 * (b0 * c2 - b2 * c0)
                      + a2 * (b0 * c1 - b1 * c0));
        out[i] = i % 2 == 0 ? det : -det;
    }
    norm = sqrt(out[0] * out[0] + out[1] * out[1] + out[2] * out[2] + out[3] * out[3]);
    if (norm == 0.0) return;
    for (i = 0; i < 4; i++) {
        if (fabs(out[i]) > 1e-12 * norm) {
            sign = out[i] > 0.0 ? 1.0 : -1.0;
            break;
        }
    }
    scale = sign / norm;
    for (i = 0; i < 4; i++) out[i] *= scale;
}

static void task_inertia(const va_params *P, double jac[4][3], double out[3][3])
{
    int i;
    double m00 = P->alloc_platform_mass, m11 = P->alloc_platform_mass;
    double m22 = P->alloc_platform_inertia, m01 = 0.0, m02 = 0.0, m12 = 0.0;
    for (i = 0; i < 4; i++) {
        double mc = P->carriage_mass[i];
        m00 += mc * jac[i][0] * jac[i][0];
        m11 += mc * jac[i][1] * jac[i][1];
        m22 += mc * jac[i][2] * jac[i][2];
        m01 += mc * jac[i][0] * jac[i][1];
        m02 += mc * jac[i][0] * jac[i][2];
        m12 += mc * jac[i][1] * jac[i][2];
    }
    out[0][0] = m00;
    out[1][1] = m11;
    out[2][2] = m22;
    out[0][1] = out[1][0] = m01;
    out[0][2] = out[2][0] = m02;
    out[1][2] = out[2][1] = m12;
}

/* ---- servo law (servo/law.py servo_step, servo_applied) ------------------------------ */
/* n independent axes: the three task axes of the QP controller, or a joint PID's joints. */
static void servo_step(const double (*coef)[VA_N_COEF], double (*state)[VA_N_STATE], int n,
                       const double *y, const double *r, const double *rd, const double *rdd,
                       int integrate, double *out)
{
    int i;
    for (i = 0; i < n; i++) {
        const double *k = coef[i];
        double *s = state[i];
        double dt = k[VA_COEF_DT], delay = k[VA_COEF_DELAY];
        double innov = y[i] - s[VA_ST_POS];
        double p = s[VA_ST_POS] + k[VA_COEF_L_POS] * innov;
        double v = s[VA_ST_VEL] + k[VA_COEF_L_VEL] * innov;
        double a_prev = s[VA_ST_CMD], p_ctl, v_ctl, e_meas, fb, filt, a, applied;
        if (delay > 0.5) {
            p_ctl = p + dt * v + 0.5 * dt * dt * a_prev;
            v_ctl = v + dt * a_prev;
        } else {
            p_ctl = p;
            v_ctl = v;
        }
        e_meas = r[i] - delay * dt * rd[i] - y[i];
        if (integrate && fabs(e_meas) > k[VA_COEF_I_DEADBAND]) {
            double lim = k[VA_COEF_I_LIMIT];
            s[VA_ST_INT] = dmin(dmax(s[VA_ST_INT] + dt * e_meas, -lim), lim);
        }
        fb = (k[VA_COEF_KP] * (r[i] - p_ctl) + k[VA_COEF_KD] * (rd[i] - v_ctl)
              + k[VA_COEF_KI] * s[VA_ST_INT]);
        filt = k[VA_COEF_B0] * fb + s[VA_ST_F1];
        s[VA_ST_F1] = k[VA_COEF_B1] * fb - k[VA_COEF_A1] * filt + s[VA_ST_F2];
        s[VA_ST_F2] = k[VA_COEF_B2] * fb - k[VA_COEF_A2] * filt;
        a = rdd[i] + filt;
        applied = delay > 0.5 ? a_prev : a;
        s[VA_ST_POS] = p + dt * v + 0.5 * dt * dt * applied;
        s[VA_ST_VEL] = v + dt * applied;
        s[VA_ST_CMD] = a;
        out[i] = a;
    }
}

/* The accelerations the drive really applies for the last command (a saturated one). */
static void servo_applied(const double (*coef)[VA_N_COEF], double (*state)[VA_N_STATE], int n,
                          const double *applied)
{
    int i;
    for (i = 0; i < n; i++) {
        double dt = coef[i][VA_COEF_DT], delta = applied[i] - state[i][VA_ST_CMD];
        if (coef[i][VA_COEF_DELAY] < 0.5) { /* the prediction already used the command */
            state[i][VA_ST_POS] += 0.5 * dt * dt * delta;
            state[i][VA_ST_VEL] += dt * delta;
        }
        state[i][VA_ST_CMD] = applied[i];
    }
}

/* The rest detector (controllers/base.py RestDetector): an encoder moved more than
 * p.rest_tol from the anchor (1), which then moves to the readings; or not (0). */
static int rest_moved(va_ctx *c, const double enc[4])
{
    int i, moved = 0;
    for (i = 0; i < 4; i++)
        if (fabs(enc[i] - c->rest_anchor[i]) > c->p.rest_tol) moved = 1;
    if (moved)
        for (i = 0; i < 4; i++) c->rest_anchor[i] = enc[i];
    return moved;
}

/* ---- the task kernel (redundant_qp.py _task_kernel) ---------------------------------- */
static double task_kernel(va_ctx *c, const double enc[4], const ref_sample *ref, int integrate,
                          double bleed, int hold_only, int *moved_out)
{
    const va_params *P = &c->p;
    int i, j, k, moved = rest_moved(c, enc);
    double acc[3], jac[4][3], fric[4], mp[3], cs, sn, internal = 0.0;
    for (i = 0; i < 4; i++) {
        double vel = (enc[i] - c->enc_prev[i]) / P->task_dt;
        c->vel_filt[i] += P->task_alpha * (vel - c->vel_filt[i]);
        c->enc_prev[i] = enc[i];
        c->qd[i] = c->vel_filt[i];
    }
    for (k = 0; k < 3; k++)
        c->servo[k][VA_ST_INT] = c->int_base[k] + (c->servo[k][VA_ST_INT] - c->int_base[k])
                                 * bleed;
    servo_step(P->servo_coef, c->servo, 3, c->pose, ref->pose, ref->vel, ref->acc, integrate,
               acc);
    if (hold_only)
        for (k = 0; k < 3; k++) acc[k] = P->servo_coef[k][VA_COEF_KI] * c->servo[k][VA_ST_INT];
    cs = cos(c->pose[2]);
    sn = sin(c->pose[2]);
    for (i = 0; i < 4; i++) {
        jac[i][0] = P->ik_coef[i][VA_IK_AX];
        jac[i][1] = P->ik_coef[i][VA_IK_AY];
        jac[i][2] = jacobian_phi(P, i, cs, sn);
    }
    for (i = 0; i < 4; i++) {
        double v = ref->qd[i];
        double ratio = v / P->task_vs; /* squared by a product, as the compiled Python */
        double level = P->task_fc + (P->task_fs - P->task_fc) * exp(-(ratio * ratio));
        fric[i] = level * v / (fabs(v) + P->task_veps) + P->task_fv * v;
    }
    mp[0] = P->task_mp;
    mp[1] = P->task_mp;
    mp[2] = P->task_ip;
    for (k = 0; k < 3; k++) {
        double total = mp[k] * acc[k];
        for (i = 0; i < 4; i++) {
            double jv = 0.0;
            for (j = 0; j < 3; j++) jv += jac[i][j] * acc[j];
            total += jac[i][k] * (P->task_mc * jv + fric[i]);
        }
        c->wrench[k] = total;
    }
    for (i = 0; i < 4; i++) internal += fric[i] * P->null0[i];
    *moved_out = moved;
    return internal;
}

/* ---- relief phase machine (controllers/relief.py) ------------------------------------ */
static double decay_frequency(const va_params *P, int relieve)
{
    return relieve ? P->relief_relief_frequency : P->relief_frequency;
}

static double decay_time(const va_ctx *c, int relieve, int trim)
{
    const va_params *P = &c->p;
    double span, frequency, half_periods;
    if (!c->relief_enabled) return 0.0;
    span = relieve ? P->relief_relief_decay
                   : trim ? P->relief_trim_decay : P->relief_settle_decay;
    frequency = decay_frequency(P, relieve);
    half_periods = dmax(1.0, ceil(2.0 * span * frequency));
    return half_periods / (2.0 * frequency);
}

static int relief_update(va_ctx *c, double t, int reference_over, int within, int timed_out,
                         int relieve)
{
    const va_params *P = &c->p;
    if (c->phase == VA_PHASE_MOVE && reference_over) c->phase = VA_PHASE_SETTLE;
    if (c->phase == VA_PHASE_SETTLE) {
        int held;
        if (!within) {
            c->within_set = 0;
        } else if (!c->within_set) {
            c->within_set = 1;
            c->within_since = t;
        }
        held = c->within_set && t - c->within_since >= P->relief_window;
        if (held || timed_out) {
            c->phase = VA_PHASE_RELIEF;
            c->decay_t0 = t;
            c->decay_sign = 1.0;
            if (P->relief_continuous) {
                double half = 0.5 / P->relief_frequency;
                double k = ceil((t - c->dither_t0) / half - 1e-9);
                c->decay_t0 = c->dither_t0 + k * half;
                c->decay_sign = fmod(k, 2.0) != 0.0 ? -1.0 : 1.0;
            }
            c->decay = decay_time(c, relieve, c->trimming && !relieve);
            c->decay_f = decay_frequency(P, relieve);
            c->decay_from = relieve ? P->relief_relief_amplitude * P->relief_slip_force
                                    : P->relief_amplitude_n;
        }
    }
    if (c->phase == VA_PHASE_RELIEF && t - c->decay_t0 >= c->decay) c->phase = VA_PHASE_DONE;
    return c->phase;
}

static double relief_dither(const va_ctx *c, double t)
{
    const va_params *P = &c->p;
    double tau, start, amplitude;
    if (!c->relief_enabled || c->phase == VA_PHASE_IDLE || c->phase == VA_PHASE_MOVE
        || c->phase == VA_PHASE_DONE)
        return 0.0;
    if (c->phase != VA_PHASE_RELIEF || t < c->decay_t0)
        return P->relief_amplitude_n * sin(2.0 * VA_PI * P->relief_frequency
                                           * (t - c->dither_t0));
    tau = t - c->decay_t0;
    start = c->decay_from;
    amplitude = start * pow(P->relief_floor_n / start, tau / c->decay);
    return c->decay_sign * amplitude * sin(2.0 * VA_PI * c->decay_f * tau);
}

/* ---- allocation: fill and check (allocation/_kernels.py) ----------------------------- */
static double tol_(const va_params *P, double value, double bound)
{
    return P->verify_atol + P->verify_rtol * dmax(fabs(value), fabs(bound));
}

static int rows_verdict(const va_params *P, double G[4][4], double bl[8], double bu[8])
{
    int k, i, j, verdict = 0;
    for (k = 0; k < 8; k++) {
        double lo = bl[k], hi = bu[k];
        if (lo != lo || hi != hi) {
            verdict |= REJECT_NONFINITE;
            continue;
        }
        if (fabs(lo) == VA_INF) lo = lo > 0.0 ? P->big : -P->big;
        if (fabs(hi) == VA_INF) hi = hi > 0.0 ? P->big : -P->big;
        if (lo > hi) {
            if (lo - hi > tol_(P, lo, hi))
                verdict |= REJECT_CONTRADICTORY;
            else
                lo = hi = 0.5 * (lo + hi);
        }
        bl[k] = lo;
        bu[k] = hi;
    }
    if (verdict) return verdict;
    for (i = 0; i < 4; i++) {
        double reach_lo = 0.0, reach_hi = 0.0, lo, hi;
        for (j = 0; j < 4; j++) {
            double a = G[i][j] * bl[j], b = G[i][j] * bu[j];
            reach_lo += dmin(a, b);
            reach_hi += dmax(a, b);
        }
        lo = bl[4 + i];
        hi = bu[4 + i];
        if (reach_lo - hi > tol_(P, reach_lo, hi) || lo - reach_hi > tol_(P, lo, reach_hi))
            verdict |= REJECT_UNREACHABLE;
    }
    return verdict;
}

static int fill(va_ctx *c, double phi, const double wrench[3], double target, const double q[4],
                const double qd[4])
{
    const va_params *P = &c->p;
    int i, j, k, changed = 0;
    double probe = phi * 0.0 + target * 0.0, cs, sn, w[3], mass[3][3], minv_jt[4][4];
    double m00, m11, m22, m01, m02, m12, c00, c01, c02, c11, c12, c22, det;
    for (k = 0; k < 3; k++) probe += wrench[k] * 0.0;
    for (i = 0; i < 4; i++) probe += q[i] * 0.0 + qd[i] * 0.0;
    cs = cos(phi);
    sn = sin(phi);
    jacobian(P, cs, sn, c->jac);
    null_vector(c->jac, c->n);
    for (k = 0; k < 3; k++) {
        double col = 0.0;
        for (i = 0; i < 4; i++) col += c->jac[i][k] * c->jac[i][k];
        w[k] = 1.0 / col;
    }
    for (i = 0; i < 4; i++) {
        double jw_w = 0.0;
        for (k = 0; k < 3; k++) jw_w += c->jac[i][k] * w[k] * wrench[k];
        c->c[i] = -2.0 * (jw_w + P->alloc_rho * target * c->n[i] + P->alloc_eps * c->u_prev[i]);
        probe += c->c[i] * 0.0;
        for (j = 0; j < 4; j++) {
            double acc = 0.0, value;
            for (k = 0; k < 3; k++) acc += c->jac[i][k] * w[k] * c->jac[j][k];
            value = 2.0 * (acc + P->alloc_rho * c->n[i] * c->n[j] + (i == j ? P->alloc_eps : 0.0));
            probe += value * 0.0;
            if (fabs(value - c->H[i][j]) > P->h_tol) {
                changed |= CHANGED_H;
                c->H[i][j] = value;
            }
        }
    }
    task_inertia(P, c->jac, mass);
    m00 = mass[0][0];
    m11 = mass[1][1];
    m22 = mass[2][2];
    m01 = mass[0][1];
    m02 = mass[0][2];
    m12 = mass[1][2];
    c00 = m11 * m22 - m12 * m12;
    c01 = m02 * m12 - m01 * m22;
    c02 = m01 * m12 - m02 * m11;
    c11 = m00 * m22 - m02 * m02;
    c12 = m01 * m02 - m00 * m12;
    c22 = m00 * m11 - m01 * m01;
    det = m00 * c00 + m01 * c01 + m02 * c02;
    for (j = 0; j < 4; j++) {
        double x = c->jac[j][0], y = c->jac[j][1], z = c->jac[j][2];
        minv_jt[0][j] = (c00 * x + c01 * y + c02 * z) / det;
        minv_jt[1][j] = (c01 * x + c11 * y + c12 * z) / det;
        minv_jt[2][j] = (c02 * x + c12 * y + c22 * z) / det;
    }
    for (i = 0; i < 4; i++) {
        double norm = 0.0, up, down, v_hi, v_lo;
        for (j = 0; j < 4; j++) {
            double acc = 0.0;
            for (k = 0; k < 3; k++) acc += c->jac[i][k] * minv_jt[k][j];
            minv_jt[3][j] = acc;
            norm += acc * acc;
        }
        norm = sqrt(norm);
        for (j = 0; j < 4; j++) {
            double value = minv_jt[3][j] / norm;
            probe += value * 0.0;
            if (fabs(value - c->G[i][j]) > P->g_tol) {
                changed |= CHANGED_G;
                c->G[i][j] = value;
            }
        }
        up = P->alloc_room - q[i];
        down = P->alloc_room + q[i];
        v_hi = dmin(dmin(sqrt(2.0 * P->alloc_brake * dmax(up, 0.0)), P->alloc_rate * up),
                    P->alloc_vlim);
        v_lo = -dmin(dmin(sqrt(2.0 * P->alloc_brake * dmax(down, 0.0)), P->alloc_rate * down),
                     P->alloc_vlim);
        c->bu[4 + i] = (v_hi - qd[i]) / (P->alloc_dt * norm);
        c->bl[4 + i] = (v_lo - qd[i]) / (P->alloc_dt * norm);
    }
    if (probe != 0.0) return changed | REJECT_NONFINITE;
    return changed | rows_verdict(P, c->G, c->bl, c->bu);
}

/* ---- verification (allocation/_kernels.py post_kernel) ------------------------------- */
/* Returns -1 (verified), a violated constraint 0..7, or 8 (non-finite); sets *limited. */
static int post_check(const va_params *P, double u[4], double G[4][4], const double bl[8],
                      const double bu[8], int *limited)
{
    int i, j, violated = -1, active[8];
    *limited = 0;
    for (i = 0; i < 4; i++)
        if (!finite_(u[i])) return 8;
    for (i = 0; i < 4; i++)
        if (bl[i] - u[i] > tol_(P, u[i], bl[i]) || u[i] - bu[i] > tol_(P, u[i], bu[i])) return i;
    for (i = 0; i < 4; i++) u[i] = dmin(dmax(u[i], bl[i]), bu[i]);
    for (i = 0; i < 4; i++) {
        double row = 0.0, lo, hi;
        active[i] = (u[i] - bl[i] < P->active_tol) || (bu[i] - u[i] < P->active_tol);
        for (j = 0; j < 4; j++) row += G[i][j] * u[j];
        lo = bl[4 + i];
        hi = bu[4 + i];
        active[4 + i] = (row - lo < P->active_tol) || (hi - row < P->active_tol);
        if (violated == -1 && ((lo > -P->absent && lo - row > tol_(P, row, lo))
                               || (hi < P->absent && row - hi > tol_(P, row, hi)) || !finite_(row)))
            violated = 4 + i;
    }
    for (i = 0; i < 8; i++) *limited = *limited || (active[i] && bl[i] != bu[i]);
    return violated;
}

/* ---- Goldfarb-Idnani dual active set (allocation/active_set.py gi_kernel) ------------- */
static int gi_kernel(double hinv[4][4], const double lin[4], double G[4][4], const double bl[8],
                     const double bu[8], double x[4], double tol)
{
    double normals[16][4], rhs[16], lam[4], hn[4], z[4], r[4], hN[4][4], S[4][4];
    int usable[16], in_set[16], act[4], na = 0, neq = 0, k, side, i, j, outer, inner;
    for (k = 0; k < 8; k++) {
        for (side = 0; side < 2; side++) {
            int cc = 2 * k + side;
            double sign = side == 0 ? 1.0 : -1.0, bound = side == 0 ? bl[k] : bu[k];
            for (j = 0; j < 4; j++)
                normals[cc][j] = sign * (k < 4 ? (j == k ? 1.0 : 0.0) : G[k - 4][j]);
            rhs[cc] = sign * bound;
            usable[cc] = fabs(bound) < 1e19;
            in_set[cc] = 0;
        }
    }
    for (i = 0; i < 4; i++) {
        double acc = 0.0;
        for (j = 0; j < 4; j++) acc -= hinv[i][j] * lin[j];
        x[i] = acc;
        lam[i] = 0.0;
    }
    for (outer = 0; outer < GI_MAX_ADD; outer++) {
        int p = -1, equality = 0, added = 0;
        double lam_p = 0.0;
        for (k = 0; k < 8; k++) {
            if (bl[k] == bu[k] && usable[2 * k] && !in_set[2 * k]) {
                p = 2 * k;
                equality = 1;
                break;
            }
        }
        if (p < 0) {
            double worst = -tol;
            int cc;
            for (cc = 0; cc < 16; cc++) {
                if (usable[cc] && !in_set[cc] && !(bl[cc / 2] == bu[cc / 2])) {
                    double s = -rhs[cc];
                    for (j = 0; j < 4; j++) s += normals[cc][j] * x[j];
                    if (s < worst) {
                        worst = s;
                        p = cc;
                    }
                }
            }
        }
        if (p < 0) return GI_OPTIMAL;
        for (inner = 0; inner < GI_MAX_DROP; inner++) {
            int a, b, c2, drop = -1;
            double zn = 0.0, nhn = 0.0, t1 = VA_INF, t2, s_p, t;
            for (i = 0; i < 4; i++) {
                double acc = 0.0;
                for (j = 0; j < 4; j++) acc += hinv[i][j] * normals[p][j];
                hn[i] = acc;
            }
            for (a = 0; a < na; a++) {
                for (i = 0; i < 4; i++) {
                    double acc = 0.0;
                    for (j = 0; j < 4; j++) acc += hinv[i][j] * normals[act[a]][j];
                    hN[i][a] = acc;
                }
            }
            for (a = 0; a < na; a++) {
                double acc = 0.0;
                for (i = 0; i < 4; i++) acc += normals[act[a]][i] * hn[i];
                r[a] = acc;
                for (b = 0; b < na; b++) {
                    acc = 0.0;
                    for (i = 0; i < 4; i++) acc += normals[act[a]][i] * hN[i][b];
                    S[a][b] = acc;
                }
            }
            for (a = 0; a < na; a++) {
                for (b = 0; b <= a; b++) {
                    double acc = S[a][b];
                    for (c2 = 0; c2 < b; c2++) acc -= S[a][c2] * S[b][c2];
                    if (a == b) {
                        if (acc <= 1e-14 * (1.0 + fabs(S[a][a]))) return GI_NO_PROGRESS;
                        S[a][a] = sqrt(acc);
                    } else {
                        S[a][b] = acc / S[b][b];
                    }
                }
            }
            for (a = 0; a < na; a++) {
                double acc = r[a];
                for (b = 0; b < a; b++) acc -= S[a][b] * r[b];
                r[a] = acc / S[a][a];
            }
            for (a = na - 1; a >= 0; a--) {
                double acc = r[a];
                for (b = a + 1; b < na; b++) acc -= S[b][a] * r[b];
                r[a] = acc / S[a][a];
            }
            for (i = 0; i < 4; i++) {
                double acc = hn[i];
                for (a = 0; a < na; a++) acc -= hN[i][a] * r[a];
                z[i] = acc;
                zn += acc * normals[p][i];
                nhn += hn[i] * normals[p][i];
            }
            for (a = neq; a < na; a++) {
                if (r[a] > 1e-14 && lam[a] / r[a] < t1) {
                    t1 = lam[a] / r[a];
                    drop = a;
                }
            }
            s_p = -rhs[p];
            for (j = 0; j < 4; j++) s_p += normals[p][j] * x[j];
            t2 = fabs(zn) <= 1e-12 * fabs(nhn) ? VA_INF : -s_p / zn;
            if (equality) {
                t1 = VA_INF;
                drop = -1;
            }
            t = dmin(t1, t2);
            if (t == VA_INF) return GI_INFEASIBLE;
            if (t2 != VA_INF)
                for (i = 0; i < 4; i++) x[i] += t * z[i];
            for (a = 0; a < na; a++) lam[a] -= t * r[a];
            lam_p += t;
            if (t2 <= t1) {
                act[na] = p;
                lam[na] = lam_p;
                in_set[p] = 1;
                if (equality) {
                    if (na > neq) {
                        int ta = act[neq];
                        double tl = lam[neq];
                        act[neq] = act[na];
                        act[na] = ta;
                        lam[neq] = lam[na];
                        lam[na] = tl;
                    }
                    neq++;
                }
                na++;
                added = 1;
                break;
            }
            in_set[act[drop]] = 0;
            for (a = drop; a < na - 1; a++) {
                act[a] = act[a + 1];
                lam[a] = lam[a + 1];
            }
            na--;
        }
        if (!added) return GI_NO_PROGRESS;
    }
    return GI_NO_PROGRESS;
}

/* ---- the safe command (allocation/_safe_kernel.py) ----------------------------------- */
static int spd_inverse(double H[4][4], double out[4][4])
{
    double L[4][4] = {{0.0}}, y[4];
    int i, j, k, col;
    for (i = 0; i < 4; i++) {
        for (j = 0; j <= i; j++) {
            double acc = H[i][j];
            for (k = 0; k < j; k++) acc -= L[i][k] * L[j][k];
            if (i == j) {
                if (!(acc > 1e-12 * (1.0 + fabs(H[i][i]))) || !finite_(acc)) return 0;
                L[i][i] = sqrt(acc);
            } else {
                L[i][j] = acc / L[j][j];
            }
        }
    }
    for (col = 0; col < 4; col++) {
        for (i = 0; i < 4; i++) {
            double acc = i == col ? 1.0 : 0.0;
            for (k = 0; k < i; k++) acc -= L[i][k] * y[k];
            y[i] = acc / L[i][i];
        }
        for (i = 3; i >= 0; i--) {
            double acc = y[i];
            for (k = i + 1; k < 4; k++) acc -= L[k][i] * out[k][col];
            out[i][col] = acc / L[i][i];
        }
    }
    return 1;
}

static int within_(const va_params *P, const double x[4], double G[4][4], const double sl[8],
                   const double su[8])
{
    int k, j;
    for (k = 0; k < 8; k++) {
        double v;
        if (k < 4) {
            v = x[k];
        } else {
            v = 0.0;
            for (j = 0; j < 4; j++) v += G[k - 4][j] * x[j];
        }
        if (!finite_(v)) return 0;
        if (sl[k] > -P->absent && sl[k] - v > tol_(P, v, sl[k])) return 0;
        if (su[k] < P->absent && v - su[k] > tol_(P, v, su[k])) return 0;
    }
    return 1;
}

static int safe_command(const va_params *P, double H[4][4], const double c[4], double G[4][4],
                        const double bl[8], const double bu[8], int first, double x[4])
{
    double hinv[4][4], h1[4][4], c1[4], sl[8], su[8];
    static const double zeros[4] = {0.0, 0.0, 0.0, 0.0};
    int i, j, k;
    if (first <= SAFE_EXACT) {
        if (spd_inverse(H, hinv) && gi_kernel(hinv, c, G, bl, bu, x, P->safe_tol) == GI_OPTIMAL
            && within_(P, x, G, bl, bu)) {
            for (k = 0; k < 4; k++) x[k] = dmin(dmax(x[k], bl[k]), bu[k]);
            return SAFE_EXACT;
        }
        /* (the Python kernel here also proves whether the rows admit any u: a status only) */
    }
    if (first <= SAFE_BRAKING) {
        for (i = 0; i < 4; i++) {
            c1[i] = P->safe_tracking_weight * c[i];
            for (j = 0; j < 4; j++) h1[i][j] = P->safe_tracking_weight * H[i][j];
        }
        for (k = 0; k < 4; k++) {
            sl[k] = bl[k];
            su[k] = bu[k];
        }
        for (i = 0; i < 4; i++) {
            double lo = bl[4 + i], hi = bu[4 + i], new_lo = dmin(lo, 0.0), new_hi = dmax(hi, 0.0);
            if (hi < 0.0 || lo > 0.0) {
                double reach_lo = 0.0, reach_hi = 0.0, target;
                for (j = 0; j < 4; j++) {
                    double a = G[i][j] * bl[j], b = G[i][j] * bu[j];
                    reach_lo += dmin(a, b);
                    reach_hi += dmax(a, b);
                }
                if (hi < 0.0) {
                    new_hi = 0.0;
                    target = dmax(hi, reach_lo);
                } else {
                    target = dmin(lo, reach_hi);
                }
                if (lo > 0.0) new_lo = 0.0;
                for (j = 0; j < 4; j++) {
                    c1[j] -= 2.0 * target * G[i][j];
                    for (k = 0; k < 4; k++) h1[j][k] += 2.0 * G[i][j] * G[i][k];
                }
            }
            sl[4 + i] = new_lo;
            su[4 + i] = new_hi;
        }
        if (spd_inverse(h1, hinv) && gi_kernel(hinv, c1, G, sl, su, x, P->safe_tol) == GI_OPTIMAL
            && within_(P, x, G, sl, su)) {
            for (k = 0; k < 4; k++) x[k] = dmin(dmax(x[k], bl[k]), bu[k]);
            return SAFE_BRAKING;
        }
    }
    for (k = 0; k < 4; k++) x[k] = bl[k] <= bu[k] ? dmin(dmax(zeros[k], bl[k]), bu[k]) : 0.0;
    return SAFE_ZERO;
}

/* ---- one allocation (allocator.py allocate_fast) ------------------------------------- */
static void allocate(va_ctx *c, double phi, const double wrench[3], double target,
                     const double q[4], const double qd[4])
{
    const va_params *P = &c->p;
    int code = fill(c, phi, wrench, target, q, qd), first, limited, k;
    double u[4];
    if (code & CHANGED_H) c->hinv_stale = 1;
    c->have_allocation = 1;
    if (code & REJECTED) {
        first = (code & REJECT_NONFINITE) ? SAFE_ZERO : SAFE_BRAKING;
    } else {
        int flag = GI_NO_PROGRESS;
        if (c->hinv_stale && spd_inverse(c->H, c->hinv)) c->hinv_stale = 0;
        if (!c->hinv_stale) flag = gi_kernel(c->hinv, c->c, c->G, c->bl, c->bu, u, P->gi_tol);
        if (flag == GI_OPTIMAL && post_check(P, u, c->G, c->bl, c->bu, &limited) == -1) {
            for (k = 0; k < 4; k++) c->u[k] = c->u_prev[k] = u[k];
            c->alloc_found = 1;
            c->alloc_limited = limited;
            c->alloc_safe_stage = -1;
            return;
        }
        c->hinv_stale = 1; /* the backend failed: it starts afresh (as the Python reset) */
        first = SAFE_EXACT;
    }
    c->alloc_safe_stage = safe_command(P, c->H, c->c, c->G, c->bl, c->bu, first, u);
    post_check(P, u, c->G, c->bl, c->bu, &limited);
    for (k = 0; k < 4; k++) c->u[k] = c->u_prev[k] = u[k];
    c->alloc_found = 0;
    c->alloc_limited = limited;
}

/* ---- the controller ------------------------------------------------------------------ */
/* The params that size a buffer or choose a branch, within what the code was built for. */
static int params_usable(const va_params *P)
{
    int kind_ok = P->kind == VA_KIND_QP
                  || (P->kind == VA_KIND_JOINT_PID && P->joint_axes >= 1 && P->joint_axes <= 4);
    return kind_ok && P->delay >= 0 && P->dither_period >= 1
           && P->dither_period <= VA_MAX_DITHER_PERIOD && P->learn_periods >= 0 && P->dt > 0.0
           && P->paper_h > 0.0 && (P->failed == 0 || P->failed == 1)
           && (P->pose_mean == 0 || P->pose_mean == 1);
}

int va_init(va_ctx *ctx, const va_params *params)
{
    const va_params *P = &ctx->p;
    int i;
    unsigned char *p = (unsigned char *)ctx;
    unsigned long n;
    double bl[8], bu[8];
    static const double zeros[4] = {0.0, 0.0, 0.0, 0.0};
    if (params == 0 || !params_usable(params)) return VA_ERROR_ARGUMENT;
    for (n = 0; n < sizeof(*ctx); n++) p[n] = 0;
    ctx->p = *params;
    ctx->phase = VA_PHASE_IDLE;
    ctx->relief_enabled = P->relief_enabled;
    ctx->tolerance = P->settle_tolerance;
    ctx->hinv_stale = 1;
    ctx->decay_sign = 1.0;
    ctx->decay_f = P->relief_frequency;
    ctx->decay_from = P->relief_amplitude_n;
    ctx->t_last = 0.0;
    ctx->err_max = VA_INF;
    if (P->kind != VA_KIND_QP) return 0; /* a joint PID: no allocation */
    for (i = 0; i < 4; i++) {
        ctx->bl[i] = P->force_lo[i];
        ctx->bu[i] = P->force_hi[i];
        ctx->bl[4 + i] = -P->big;
        ctx->bu[4 + i] = P->big;
    }
    /* the QP data at home, as the Python allocator's construction leaves it (its warm-up
       fill): H and G are rewritten per step only where they moved beyond H_TOL / G_TOL, so
       this is where they start; the bounds are kept */
    for (i = 0; i < 8; i++) {
        bl[i] = ctx->bl[i];
        bu[i] = ctx->bu[i];
    }
    fill(ctx, 0.0, zeros, 0.0, zeros, zeros);
    for (i = 0; i < 8; i++) {
        ctx->bl[i] = bl[i];
        ctx->bu[i] = bu[i];
    }
    return 0;
}

/* the settle's recent peak error: blocks of p.trim_spread_periods (relief.py RecentPeak) */
static void peak_reset(va_ctx *c)
{
    c->peak_cur = 0.0;
    c->peak_prev = 0.0;
    c->peak_n = 0;
}

static void peak_add(va_ctx *c, double sample)
{
    if (c->peak_n == c->p.trim_spread_periods) {
        c->peak_prev = c->peak_cur;
        c->peak_cur = 0.0;
        c->peak_n = 0;
    }
    c->peak_cur = dmax(c->peak_cur, sample);
    c->peak_n += 1;
}

static double peak_value(const va_ctx *c) { return dmax(c->peak_cur, c->peak_prev); }

static int begin(va_ctx *c, double t, const double enc[4], const double q_end[4],
                 double settle_tolerance, int relief)
{
    const va_params *P = &c->p;
    int i, k, qp = P->kind == VA_KIND_QP, n = qp ? 3 : P->joint_axes, hold;
    double pose[3];
    if (!finite_(t) || relief < -1 || relief > 1) return VA_ERROR_ARGUMENT;
    for (i = 0; i < 4; i++)
        if (!finite_(enc[i]) || !finite_(q_end[i])) return VA_ERROR_ARGUMENT;
    for (i = 0; i < 4; i++)
        if (fabs(q_end[i]) - P->usable_stroke > 0.0) return VA_ERROR_STROKE;
    if (qp) { /* the QP positions by the FK; a joint PID by the joints themselves */
        if (paper_forward(P, enc, pose) != 0) return VA_ERROR_ARGUMENT;
        for (k = 0; k < 3; k++) c->pose[k] = pose[k];
    }
    hold = relief < 0 ? P->relief : relief; /* the hold after alignment */
    c->t0 = t;
    c->t_last = t;
    c->err_max = VA_INF;
    c->dither_t0 = t;
    c->trims = 0;
    c->trimming = 0;
    peak_reset(c);
    c->at_rest = 0;
    for (i = 0; i < 4; i++) c->u[i] = 0.0;
    c->fault = 0;
    c->tolerance = (settle_tolerance >= 0.0) ? dmax(P->settle_tolerance, settle_tolerance)
                                             : P->settle_tolerance;
    c->relieve = qp && hold && !P->failed;
    if (!qp) /* a joint PID's dither would move the aligned platform: off in the hold */
        c->relief_enabled = P->relief_enabled && !hold;
    else if (P->pose_mean) /* the failed-drive dither: off in a hold with relief */
        c->relief_enabled = !hold;
    c->mean_count = 0;
    c->mean_next = 0;
    /* a learned force below P->move_force_max lasted for its move (MOVE_FORCE_MAX) */
    if (c->started && c->learned && learned_force(c) < P->move_force_max)
        for (k = 0; k < 3; k++) c->servo[k][VA_ST_INT] = c->int_base[k];
    for (k = 0; k < n; k++) { /* at rest at the measured pose (QP) or joints */
        if (!c->started) {
            for (i = 0; i < VA_N_STATE; i++) c->servo[k][i] = 0.0;
        }
        c->servo[k][VA_ST_POS] = qp ? c->pose[k] : enc[k];
        c->servo[k][VA_ST_VEL] = 0.0;
    }
    c->started = 1;
    for (i = 0; i < 4; i++) {
        c->enc_prev[i] = enc[i];
        c->vel_filt[i] = 0.0;
        c->rest_anchor[i] = enc[i];
        c->u_prev[i] = 0.0;
    }
    c->rest_since = t;
    c->phase = VA_PHASE_MOVE;
    c->within_set = 0;
    c->after_move = 0;
    c->learned = 0;
    for (k = 0; k < 3; k++) c->int_base[k] = c->servo[k][VA_ST_INT];
    c->internal_command = P->preload;
    c->have_reference = 1;
    return 0;
}

int va_reset_hold(va_ctx *ctx, double t, const double enc[4], const double pose[3],
                  double settle_tolerance, int relief)
{
    const va_params *P = &ctx->p;
    double q[4], cs, sn;
    int i, code;
    for (i = 0; i < 3; i++)
        if (!finite_(pose[i])) return VA_ERROR_ARGUMENT;
    cs = cos(pose[2]);
    sn = sin(pose[2]);
    /* summed in the order of the Python IK's matrix product (Stage.inverse), so that a hold's
       joint targets (a joint PID's) are Python's to the bit */
    for (i = 0; i < 4; i++)
        q[i] = ((P->ik_coef[i][VA_IK_AX] * pose[0] + P->ik_coef[i][VA_IK_ALPHA] * cs)
                + (P->ik_coef[i][VA_IK_AY] * pose[1] + P->ik_coef[i][VA_IK_BETA] * sn))
               - P->ik_coef[i][VA_IK_K];
    code = begin(ctx, t, enc, q, settle_tolerance, relief);
    if (code) return code;
    for (i = 0; i < 4; i++) ctx->ref_q1[i] = q[i];
    ctx->ref_kind = 0;
    ctx->ref_duration = 0.0;
    for (i = 0; i < 3; i++) ctx->ref_goal[i] = ctx->ref_start[i] = ctx->goal[i] = pose[i];
    return 0;
}

static void z_of_pose(const va_params *P, const double pose[3], double z[3])
{
    z[0] = pose[0];
    z[1] = pose[1];
    z[2] = 0.5 * P->paper_h * (cos(pose[2]) + sin(pose[2]) - 1.0);
}

int va_reset_line(va_ctx *ctx, double t, const double enc[4], const va_line *line,
                  double settle_tolerance, int relief)
{
    const va_params *P = &ctx->p;
    int i, code, n = line->n_segments;
    double z1[3];
    if (!(line->duration >= 0.0) || !finite_(line->duration)) return VA_ERROR_ARGUMENT;
    for (i = 0; i < 3; i++)
        if (!finite_(line->start[i]) || !finite_(line->goal[i])) return VA_ERROR_ARGUMENT;
    if (line->law == VA_LAW_JERK) {
        if (n < 1 || n > VA_MAX_SEGMENTS || line->nodes == 0 || line->jerk == 0
            || !(line->duration > 0.0))
            return VA_ERROR_ARGUMENT;
    } else if (line->law != VA_LAW_QUINTIC) {
        return VA_ERROR_ARGUMENT;
    }
    code = begin(ctx, t, enc, line->q1, settle_tolerance, relief);
    if (code) return code;
    ctx->ref_kind = 1;
    ctx->ref_law = line->law;
    ctx->ref_duration = line->duration;
    ctx->ref_n = line->law == VA_LAW_JERK ? n : 0;
    for (i = 0; i < ctx->ref_n; i++) {
        ctx->ref_nodes[3 * i] = line->nodes[3 * i];
        ctx->ref_nodes[3 * i + 1] = line->nodes[3 * i + 1];
        ctx->ref_nodes[3 * i + 2] = line->nodes[3 * i + 2];
        ctx->ref_jerk[i] = line->jerk[i];
    }
    if (ctx->ref_n > 0) {
        ctx->ref_nodes[3 * n] = line->nodes[3 * n];
        ctx->ref_nodes[3 * n + 1] = line->nodes[3 * n + 1];
        ctx->ref_nodes[3 * n + 2] = line->nodes[3 * n + 2];
    }
    for (i = 0; i < 4; i++) {
        ctx->ref_q0[i] = line->q0[i];
        ctx->ref_q1[i] = line->q1[i];
        ctx->ref_dq[i] = line->q1[i] - line->q0[i];
    }
    for (i = 0; i < 3; i++) {
        ctx->ref_start[i] = line->start[i];
        ctx->ref_goal[i] = ctx->goal[i] = line->goal[i];
    }
    z_of_pose(P, line->start, ctx->ref_z0);
    z_of_pose(P, line->goal, z1);
    for (i = 0; i < 3; i++) ctx->ref_dz[i] = z1[i] - ctx->ref_z0[i];
    return 0;
}

static int check_encoders(va_ctx *c, double t, const double enc[4])
{
    const va_params *P = &c->p;
    int i;
    double closure = 0.0;
    for (i = 0; i < 4; i++)
        if (!finite_(enc[i])) return VA_FAULT_ENCODER_NONFINITE;
    if (!finite_(t)) return VA_FAULT_TIME_NONFINITE;
    for (i = 0; i < 4; i++)
        if (fabs(enc[i]) > P->reading_limit) return VA_FAULT_ENCODER_RANGE;
    for (i = 0; i < 4; i++) closure += P->closure_mode[i] * enc[i];
    if (fabs(closure) > P->closure_limit) return VA_FAULT_ENCODER_CLOSURE;
    (void)c;
    return 0;
}

static double pose_error(const va_ctx *c, const double p[3])
{
    const va_params *P = &c->p;
    const double *g = c->goal;
    return dmax(dmax(fabs(g[0] - p[0]), fabs(g[1] - p[1])), fabs(g[2] - p[2]) * P->phi_arm);
}

static double learned_force(const va_ctx *c)
{
    const va_params *P = &c->p;
    int k;
    double worst = 0.0;
    for (k = 0; k < 3; k++) {
        double held = (P->servo_coef[k][VA_COEF_KI] * (c->servo[k][VA_ST_INT] - c->int_base[k])
                       * P->force_scale[k]);
        worst = dmax(worst, fabs(held));
    }
    return worst;
}

/* The mean of the last P->dither_period samples of size (<= 4) values (relief.py
 * PeriodMean.add): a dither of that period cancels; until the buffer is full, the latest. */
static void period_mean(va_ctx *c, const double *sample, int size, double *out)
{
    const va_params *P = &c->p;
    int n = P->dither_period, slot = c->mean_next, i, k;
    for (k = 0; k < size; k++) c->mean_buf[slot][k] = sample[k];
    c->mean_next = (slot + 1) % n;
    if (c->mean_count < n) c->mean_count += 1;
    for (k = 0; k < size; k++) out[k] = sample[k];
    if (c->mean_count < n) return;
    for (k = 0; k < size; k++) {
        double sum = 0.0;
        for (i = 0; i < n; i++) sum += c->mean_buf[i][k];
        out[k] = sum / n;
    }
}

/* One step of the redundant QP controller (redundant_qp.py step), the pose measured: the
 * phases, the integrator's management, the task kernel, the dither, the allocation. */
static int qp_step(va_ctx *ctx, double t, const double enc[4])
{
    const va_params *P = &ctx->p;
    int i, phase, hold_only, learning, integrate, releasing, unsaturated, moved;
    double tau, error, target, fric_internal, judged[3];
    ref_sample ref;
    tau = t - ctx->t0;
    ref_at(ctx, tau + P->delay * P->dt, &ref);
    if (P->pose_mean)
        period_mean(ctx, ctx->pose, 3, judged);
    else
        for (i = 0; i < 3; i++) judged[i] = ctx->pose[i];
    error = pose_error(ctx, judged);
    phase = relief_update(ctx, t, tau >= ctx->ref_duration, error <= ctx->tolerance,
                          ctx->trimming ? t - ctx->trim_t0 >= P->settle_max
                                        : tau >= ctx->ref_duration + P->settle_max,
                          ctx->relieve);
    if (phase == VA_PHASE_DONE && (ctx->relieve || ctx->trimming) && ctx->trims < P->trims
        && error > P->trim_error && peak_value(ctx) <= P->trim_settle_spread) {
        /* the relief proper (or a trim) left the pose off, and the settle held it closer */
        ctx->trims += 1;
        peak_reset(ctx);
        ctx->relieve = 0;
        ctx->trim_t0 = t;
        ctx->after_move = 0;
        ctx->dither_t0 = t; /* settle again (relief.py settle_again) */
        ctx->phase = VA_PHASE_SETTLE;
        ctx->within_set = 0;
        ctx->trimming = 1;
        phase = VA_PHASE_SETTLE;
    }
    if (phase == VA_PHASE_SETTLE) peak_add(ctx, error);
    /* (counted only as far as the comparison needs: no overflow in a hold of days) */
    if (phase != VA_PHASE_MOVE && ctx->after_move <= P->learn_periods) ctx->after_move += 1;
    hold_only = phase == VA_PHASE_RELIEF && ctx->relieve && error <= P->relief_deadband;
    learning = ((phase == VA_PHASE_SETTLE && error > P->integral_learn_error)
                || (ctx->trimming && phase == VA_PHASE_RELIEF && error > P->trim_learn_error))
               && ctx->after_move > P->learn_periods;
    ctx->learned = ctx->learned || learning;
    unsaturated = !ctx->have_allocation || (ctx->alloc_found && !ctx->alloc_limited);
    integrate = (P->integral && unsaturated && !hold_only
                 && (phase == VA_PHASE_MOVE || learning));
    releasing = phase != VA_PHASE_MOVE
                && !(ctx->learned && (learning || learned_force(ctx) >= P->steady_force_min));
    fric_internal = task_kernel(ctx, enc, &ref, integrate, releasing ? P->bleed : 1.0,
                                hold_only, &moved);
    if (moved) ctx->rest_since = t;
    ctx->at_rest = t - ctx->rest_since >= P->rest_window;
    if (!P->pose_mean) {
        target = P->preload + fric_internal + relief_dither(ctx, t);
    } else { /* a failed drive: the dither rotates the platform */
        double dither = relief_dither(ctx, t);
        target = P->preload + fric_internal;
        for (i = 0; i < 3; i++) ctx->wrench[i] += dither * P->dither_wrench[i];
    }
    ctx->internal_command = target;
    allocate(ctx, ctx->pose[2], ctx->wrench, target, enc, ctx->qd);
    return phase;
}

/* One step of the joint PIDs (joint_pid.py _JointPID.step) on the first p.joint_axes joints:
 * the settle judges the joint errors averaged over one dither period, the servo tracks the
 * reference's joints, the dither is in phase on every powered joint, the forces are clipped
 * to the drives' limits (and the observers told). */
static int joint_pid_step(va_ctx *ctx, double t, const double enc[4])
{
    const va_params *P = &ctx->p;
    int i, n = P->joint_axes, phase, clipped = 0;
    double tau = t - ctx->t0, error[4], judged[4], accel[4], applied[4], dither;
    ref_sample now, ahead;
    ref_at(ctx, tau, &now);
    for (i = 0; i < 4; i++) error[i] = i < n ? now.q[i] - enc[i] : 0.0;
    period_mean(ctx, error, n, judged);
    ctx->err_max = 0.0;
    for (i = 0; i < n; i++) ctx->err_max = dmax(ctx->err_max, fabs(judged[i]));
    phase = relief_update(ctx, t, tau >= ctx->ref_duration, ctx->err_max <= ctx->tolerance,
                          tau >= ctx->ref_duration + P->settle_max, 0);
    ref_at(ctx, tau + P->delay * P->dt, &ahead); /* when the command acts */
    servo_step(P->joint_coef, ctx->servo, n, enc, ahead.q, ahead.qd, ahead.qdd, P->integral,
               accel);
    dither = relief_dither(ctx, t);
    for (i = 0; i < 4; i++) {
        double u = i < n ? P->joint_mass[i] * accel[i] + dither : 0.0;
        ctx->u[i] = dmin(dmax(u, P->force_lo[i]), P->force_hi[i]);
        clipped = clipped || ctx->u[i] != u;
    }
    if (clipped) { /* tell the observers what the drive will apply */
        for (i = 0; i < n; i++) applied[i] = ctx->u[i] / P->joint_mass[i];
        servo_applied(P->joint_coef, ctx->servo, n, applied);
    }
    if (rest_moved(ctx, enc)) ctx->rest_since = t;
    ctx->at_rest = t - ctx->rest_since >= P->rest_window;
    return phase;
}

int va_step(va_ctx *ctx, double t, const double enc[4], double forces_out[4])
{
    const va_params *P = &ctx->p;
    int i, fault, phase;
    if (!ctx->have_reference) {
        for (i = 0; i < 4; i++) forces_out[i] = 0.0;
        return VA_ERROR_NOT_RESET;
    }
    if (!ctx->fault) {
        fault = check_encoders(ctx, t, enc);
        if (!fault && P->kind == VA_KIND_QP && paper_forward(P, enc, ctx->pose) != 0)
            fault = VA_FAULT_KINEMATICS;
        if (fault) {
            ctx->fault = fault;
            for (i = 0; i < 4; i++) ctx->u[i] = 0.0;
        }
    }
    if (ctx->fault) {
        for (i = 0; i < 4; i++) forces_out[i] = ctx->u[i];
        return ctx->fault;
    }
    ctx->t_last = t;
    phase = P->kind == VA_KIND_QP ? qp_step(ctx, t, enc) : joint_pid_step(ctx, t, enc);
    for (i = 0; i < 4; i++) forces_out[i] = ctx->u[i];
    return phase;
}

int va_finished_at(const va_ctx *ctx, double t)
{
    const va_params *P = &ctx->p;
    double since = t - ctx->t0;
    if (P->kind == VA_KIND_QP) return ctx->phase == VA_PHASE_DONE && ctx->at_rest;
    /* a joint PID (joint_pid.py finished): after the reference, and at the latest once its
       settle budget has passed */
    if (!ctx->have_reference || !(since >= ctx->ref_duration)) return 0;
    if (since >= ctx->ref_duration + (P->settle_max + decay_time(ctx, 0, 0) + P->rest_window))
        return 1;
    if (ctx->relief_enabled) return ctx->phase == VA_PHASE_DONE && ctx->at_rest;
    return ctx->at_rest && ctx->err_max <= ctx->tolerance;
}

int va_finished(const va_ctx *ctx) { return va_finished_at(ctx, ctx->t_last); }

unsigned long va_ctx_size(void) { return (unsigned long)sizeof(va_ctx); }

unsigned long va_params_size(void) { return (unsigned long)sizeof(va_params); }

int va_phase(const va_ctx *ctx) { return ctx->phase; }

int va_fault(const va_ctx *ctx) { return ctx->fault; }

int va_dither_enabled(const va_ctx *ctx) { return ctx->relief_enabled; }

void va_last_allocation(const va_ctx *ctx, int *found, int *limited, double *internal_target)
{
    *found = ctx->alloc_found;
    *limited = ctx->alloc_limited;
    *internal_target = ctx->internal_command;
}
