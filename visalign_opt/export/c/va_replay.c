/*
 * va_replay.c -- replays recorded test vectors through the C step and compares.
 *
 *     va_replay VECTORS            compare: same codes, forces within 1e-9 N + 1e-9 relative
 *     va_replay VECTORS --time N   also time N calls of va_step (the records replayed in a
 *                                  loop) and report median, p99.99 and worst [ns]
 *
 * Prints one JSON line; exit status 0 when every step matched.  (A test harness: it reads a
 * file and uses the clock, which the controller step itself never does.)
 *
 * Records, one per line, whitespace separated ('#' starts a comment line):
 *   H t e0 e1 e2 e3 settle_tol relief x y phi                       reset to a hold
 *   L t e0 e1 e2 e3 settle_tol relief law T n  start(3) goal(3) q0(4) q1(4)
 *     nodes(3(n+1)) jerk(n)                                          reset to a line
 *   S t e0 e1 e2 e3 code u0 u1 u2 u3                                 a step and its answer
 *   I                                                                a new controller (init)
 */
#define _POSIX_C_SOURCE 200809L
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <math.h>

#include "visalign_step.h"

#define ATOL 1e-9
#define RTOL 1e-9

typedef struct {
    char kind;
    double t, enc[4], settle, x[3], u[4];
    int relief, code;
    va_line line;
} record;

static int read_doubles(char **cursor, double *out, int n)
{
    int i;
    for (i = 0; i < n; i++) {
        char *end;
        out[i] = strtod(*cursor, &end);
        if (end == *cursor) return 0;
        *cursor = end;
    }
    return 1;
}

static int read_file(const char *path, record **out, long *count)
{
    FILE *f = fopen(path, "r");
    long cap = 1024, n = 0;
    size_t len = 0;
    char *buf = NULL;
    record *recs;
    if (!f) return 0;
    recs = malloc(cap * sizeof(record));
    while (getline(&buf, &len, f) > 0) {
        char *p = buf;
        record r;
        double v[16];
        memset(&r, 0, sizeof(r));
        while (*p == ' ') p++;
        if (*p == '#' || *p == '\n' || *p == 0) continue;
        r.kind = *p++;
        if (r.kind == 'I') goto store;
        if (!read_doubles(&p, v, 5)) return 0;
        r.t = v[0];
        memcpy(r.enc, v + 1, 4 * sizeof(double));
        if (r.kind == 'S') {
            if (!read_doubles(&p, v, 5)) return 0;
            r.code = (int)v[0];
            memcpy(r.u, v + 1, 4 * sizeof(double));
        } else if (r.kind == 'H') {
            if (!read_doubles(&p, v, 5)) return 0;
            r.settle = v[0];
            r.relief = (int)v[1];
            memcpy(r.x, v + 2, 3 * sizeof(double));
        } else if (r.kind == 'L') {
            double *nodes, *jerk;
            int nseg;
            if (!read_doubles(&p, v, 5)) return 0;
            r.settle = v[0];
            r.relief = (int)v[1];
            r.line.law = (int)v[2];
            r.line.duration = v[3];
            nseg = (int)v[4];
            r.line.n_segments = nseg;
            if (!read_doubles(&p, r.line.start, 3) || !read_doubles(&p, r.line.goal, 3)
                || !read_doubles(&p, r.line.q0, 4) || !read_doubles(&p, r.line.q1, 4))
                return 0;
            if (r.line.law == VA_LAW_JERK) {
                nodes = malloc(3 * (nseg + 1) * sizeof(double));
                jerk = malloc(nseg * sizeof(double));
                if (!read_doubles(&p, nodes, 3 * (nseg + 1)) || !read_doubles(&p, jerk, nseg))
                    return 0;
                r.line.nodes = nodes;
                r.line.jerk = jerk;
            }
        } else {
            return 0;
        }
    store:
        if (n == cap) {
            cap *= 2;
            recs = realloc(recs, cap * sizeof(record));
        }
        recs[n++] = r;
    }
    free(buf);
    fclose(f);
    *out = recs;
    *count = n;
    return 1;
}

static int apply_reset(va_ctx *ctx, const record *r)
{
    if (r->kind == 'H') return va_reset_hold(ctx, r->t, r->enc, r->x, r->settle, r->relief);
    return va_reset_line(ctx, r->t, r->enc, &r->line, r->settle, r->relief);
}

static int cmp_long(const void *a, const void *b)
{
    long x = *(const long *)a, y = *(const long *)b;
    return (x > y) - (x < y);
}

static va_ctx ctx;

int main(int argc, char **argv)
{
    record *recs;
    long n, i, steps = 0, mismatches = 0, code_mismatches = 0, first = -1, resets_failed = 0;
    long n_time = 0;
    double worst = 0.0;
    if (argc < 2 || !read_file(argv[1], &recs, &n)) {
        fprintf(stderr, "usage: va_replay VECTORS [--time N] (unreadable vectors)\n");
        return 2;
    }
    if (argc >= 4 && strcmp(argv[2], "--time") == 0) n_time = atol(argv[3]);
    if (va_init(&ctx, &va_default_params) != 0) {
        fprintf(stderr, "va_replay: va_init refused the set-up's params (visalign_params.c)\n");
        return 2;
    }
    for (i = 0; i < n; i++) {
        const record *r = &recs[i];
        if (r->kind == 'I') {
            va_init(&ctx, &va_default_params);
        } else if (r->kind != 'S') {
            if (apply_reset(&ctx, r) != 0) resets_failed++;
        } else {
            double u[4];
            int k, code = va_step(&ctx, r->t, r->enc, u), bad = code != r->code;
            if (bad) code_mismatches++;
            for (k = 0; k < 4; k++) {
                double err = fabs(u[k] - r->u[k]);
                if (err > worst) worst = err;
                if (!(err <= ATOL + RTOL * fabs(r->u[k]))) bad = 1;
            }
            if (bad) {
                mismatches++;
                if (first < 0) {
                    first = steps;
                    fprintf(stderr, "first mismatch at step %ld (t = %.9f): code %d (recorded %d), "
                            "u = %.12g %.12g %.12g %.12g (recorded %.12g %.12g %.12g %.12g)\n",
                            steps, r->t, code, r->code, u[0], u[1], u[2], u[3], r->u[0], r->u[1],
                            r->u[2], r->u[3]);
                }
            }
            steps++;
        }
    }
    printf("{\"steps\": %ld, \"mismatches\": %ld, \"code_mismatches\": %ld, "
           "\"resets_failed\": %ld, \"first_mismatch\": %ld, \"max_abs_error\": %.3e",
           steps, mismatches, code_mismatches, resets_failed, first, worst);
    if (n_time > 0 && steps > 0) {
        /* ns: every timed call; best: per recorded step, its fastest call over the passes
           (what the step costs when nothing interrupts it) */
        long *ns = malloc(n_time * sizeof(long)), *best = malloc(steps * sizeof(long));
        long done = 0, s, best_worst = 0;
        for (s = 0; s < steps; s++) best[s] = -1;
        while (done < n_time) {
            va_init(&ctx, &va_default_params);
            for (i = 0, s = 0; i < n && done < n_time; i++) {
                const record *r = &recs[i];
                if (r->kind == 'I') {
                    va_init(&ctx, &va_default_params);
                } else if (r->kind != 'S') {
                    apply_reset(&ctx, r);
                } else {
                    struct timespec a, b;
                    double u[4];
                    long dt;
                    clock_gettime(CLOCK_MONOTONIC, &a);
                    va_step(&ctx, r->t, r->enc, u);
                    clock_gettime(CLOCK_MONOTONIC, &b);
                    dt = (b.tv_sec - a.tv_sec) * 1000000000L + (b.tv_nsec - a.tv_nsec);
                    ns[done++] = dt;
                    if (best[s] < 0 || dt < best[s]) best[s] = dt;
                    s++;
                }
            }
        }
        for (s = 0; s < steps; s++)
            if (best[s] > best_worst) best_worst = best[s];
        qsort(ns, n_time, sizeof(long), cmp_long);
        printf(", \"timed_steps\": %ld, \"median_ns\": %ld, \"p999_ns\": %ld, \"p9999_ns\": %ld, "
               "\"worst_ns\": %ld, \"passes\": %ld, \"worst_uninterrupted_ns\": %ld",
               n_time, ns[n_time / 2], ns[(long)(0.999 * (n_time - 1))],
               ns[(long)(0.9999 * (n_time - 1))], ns[n_time - 1], n_time / steps, best_worst);
        free(ns);
        free(best);
    }
    printf("}\n");
    for (i = 0; i < n; i++) {
        free((void *)recs[i].line.nodes);
        free((void *)recs[i].line.jerk);
    }
    free(recs);
    return (mismatches || resets_failed) ? 1 : 0;
}
