/* The guard of the emitted model-only forward dynamics (planar2_model.c, the planar two-link
 * arm without a task) under any compiler flags: tests/test_model_only.py builds this driver
 * and the model once per flag set (two translation units, both with the flags under test).
 *
 * Each argument entry of q, qd and tau alone set to NaN, +inf and -inf must give -1 with qdd
 * zero; values are tested on their bits only. Prints one line per broken case,
 * "cases N failures F", and the status and qdd of one nominal call (hexadecimal doubles).
 */
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "planar2_model.h"
#include "nan_guard_bits.h"

#define N PLANAR2_NQ

int main(void)
{
    const double bad[3] = {from_bits(UINT64_C(0x7ff8000000000000)),
                           from_bits(UINT64_C(0x7ff0000000000000)),
                           from_bits(UINT64_C(0xfff0000000000000))};
    const char *bad_names[3] = {"nan", "+inf", "-inf"};
    const char *names[3] = {"q", "qd", "tau"};
    double args[3][N], qdd[N];
    int cases = 0, failures = 0, status, a, i, j, k;

    for (i = 0; i < N; ++i) {
        args[0][i] = i < PLANAR2_NJ ? 0.3 - 0.9 * i : 0.01 - 0.03 * (i - PLANAR2_NJ);
        args[1][i] = 0.2 * i - 0.1;
        args[2][i] = 1.0 - 0.4 * i;
    }
    for (a = 0; a < 3; ++a) {
        for (i = 0; i < N; ++i) {
            for (j = 0; j < 3; ++j) {
                const double keep = args[a][i];
                int zero = 1;
                args[a][i] = bad[j];
                for (k = 0; k < N; ++k) qdd[k] = 123.0;
                status = planar2_forward_dynamics(args[0], args[1], args[2], qdd);
                for (k = 0; k < N; ++k) zero = zero && bits(qdd[k]) == 0;
                args[a][i] = keep;
                cases++;
                if (status != -1 || !zero) {
                    failures++;
                    printf("%s[%d] = %s: status %d, qdd %s\n", names[a], i, bad_names[j],
                           status, zero ? "zero" : "NOT zero");
                }
            }
        }
    }
    status = planar2_forward_dynamics(args[0], args[1], args[2], qdd);
    printf("cases %d failures %d\n", cases, failures);
    printf("nominal %d", status);
    for (k = 0; k < N; ++k) printf(" %a", qdd[k]);
    printf("\n");
    return failures != 0;
}
