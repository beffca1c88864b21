/*
 * cyclic_task.c -- stands in for a drive's cyclic task: encoder samples in, motor forces out.
 *
 * Build it against an exported controller folder (visalign export-controller FOLDER):
 *     cc -std=c99 -Wall -Wextra -Werror -O2 -I FOLDER -o cyclic_task \
 *        examples/cyclic_task.c FOLDER/visalign_step.c FOLDER/visalign_params.c -lm
 * (visalign_params.c: the set-up's numbers, va_default_params; a drive that commissions its
 * own model fills a va_params of its own instead)
 * Run:
 *     ./cyclic_task ENCODERS.csv FORCES.csv [X Y PHI]
 *
 * ENCODERS.csv: one sample per control period, "t,U,V,W,X" (t [s], encoders [m]; a first
 * line that is not a number is a header).  The task holds the pose X Y PHI ([m], [m], [rad];
 * default home) with the relief after alignment, as the look-and-move loop's final hold does,
 * and writes "t,code,U,V,W,X" per period to FORCES.csv (code: the step's phase or fault,
 * forces [N]).  In a drive the loop body is the cyclic interrupt: read the encoders, call
 * va_step, write the forces to the current loops -- with no file, heap or clock in between.
 */
#include <stdio.h>
#include <stdlib.h>

#include "visalign_step.h"

static va_ctx ctx; /* the controller's whole state: static, no heap */

int main(int argc, char **argv)
{
    FILE *in, *out;
    char line[512];
    double pose[3] = {0.0, 0.0, 0.0};
    int started = 0, i;
    if (argc != 3 && argc != 6) {
        fprintf(stderr, "usage: cyclic_task ENCODERS.csv FORCES.csv [X Y PHI]\n");
        return 2;
    }
    for (i = 0; argc == 6 && i < 3; i++) pose[i] = strtod(argv[3 + i], NULL);
    in = fopen(argv[1], "r");
    out = fopen(argv[2], "w");
    if (!in || !out) {
        fprintf(stderr, "cyclic_task: cannot open %s or %s\n", argv[1], argv[2]);
        return 2;
    }
    if (va_init(&ctx, &va_default_params) != 0) { /* the set-up's numbers: visalign_params.c */
        fprintf(stderr, "cyclic_task: va_init refused the set-up's params\n");
        return 2;
    }
    fprintf(out, "t,code,U,V,W,X\n");
    while (fgets(line, sizeof line, in)) {
        double t, enc[4], forces[4];
        int code;
        if (sscanf(line, "%lf,%lf,%lf,%lf,%lf", &t, &enc[0], &enc[1], &enc[2], &enc[3]) != 5)
            continue; /* the header */
        if (!started) { /* the move starts at the first sample */
            if (va_reset_hold(&ctx, t, enc, pose, -1.0, 1) != 0) {
                fprintf(stderr, "cyclic_task: the hold was refused (pose beyond the stroke?)\n");
                return 1;
            }
            started = 1;
        }
        code = va_step(&ctx, t, enc, forces); /* the cyclic task's whole work */
        fprintf(out, "%.17g,%d,%.17g,%.17g,%.17g,%.17g\n", t, code, forces[0], forces[1],
                forces[2], forces[3]);
    }
    fclose(in);
    fclose(out);
    return 0;
}
