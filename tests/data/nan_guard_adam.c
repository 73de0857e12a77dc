/* The NaN and infinity guards of the emitted ADAM controller (generated/adam/c) under any
 * compiler flags: tests/test_emitted_fast_math.py builds this driver and the controller once
 * per flag set (two translation units, both with the flags under test) and runs it.
 *
 * After a few nominal steps with every term of the law active (so that the integrators and
 * the saturation flag hold values), each case writes non-finite values into the inputs, the
 * state or the parameter record and steps once from that state. It must return NOT_FINITE
 * (BAD_PARAMETER for a parameter), zero every output and leave the state unchanged, byte for
 * byte. The cases: each input alone NaN, +inf and -inf; all inputs NaN; each integrator and
 * the saturation flag NaN; each parameter NaN, +inf and -inf; a force gain so large that the
 * force part overflows. Built with -DADAM_FIXED_PARAMS (from files emitted with the gains set
 * below), the parameter cases instead check that the record is ignored: the step computes as
 * with the record unchanged. Values are tested on their bits only (no isfinite, no comparison
 * with a NaN), since the flags under test may fold those away.
 *
 * Prints one line per broken case, "cases N failures F", and the status and outputs of one
 * nominal step (hexadecimal doubles) for comparison across flag sets.
 */
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "adam_controller.h"
#include "nan_guard_bits.h"

#define N_IN (sizeof(adam_inputs) / sizeof(double))
#define N_OUT (sizeof(adam_outputs) / sizeof(double))
#define N_PARAM (sizeof(adam_params) / sizeof(double))
#define N_STATE (offsetof(adam_controller_state, params) / sizeof(double))

static int cases = 0;
static int failures = 0;

static int finite(double x)
{
    return (bits(x) & UINT64_C(0x7ff0000000000000)) != UINT64_C(0x7ff0000000000000);
}

static void nominal_inputs(adam_inputs *in, int k)
{
    const double d = 1e-3 * (double)k;
    in->theta[0] = 0.0 + d;
    in->theta[1] = 0.5235987755982988 - d;
    in->theta[2] = -0.5235987755982988 + d;
    in->e[0] = 1e-3;
    in->e[1] = 2e-3 - 0.1 * d;
    in->e[2] = -1e-3;
    in->e[3] = 3e-3 + 0.1 * d;
    in->p_d[0] = -0.9;
    in->p_d[1] = 0.37;
    in->p_d[2] = 0.05;
    in->f_n = 5.0;
    in->f_d = 10.0;
}

/* One step from a copy of `start` with `in`: the status must be `expected` (< 0), every
 * output zero and the state as it was. */
static void refused(const char *what, int index, const char *value,
                    const adam_controller_state *start, const adam_inputs *in, int expected)
{
    adam_controller_state state;
    adam_outputs out;
    double flat[N_OUT];
    int status;
    size_t i;
    int zero = 1;
    memcpy(&state, start, sizeof state);
    for (i = 0; i < N_OUT; ++i) flat[i] = 123.0;
    memcpy(&out, flat, sizeof out);
    status = adam_controller_step(&state, in, &out);
    memcpy(flat, &out, sizeof flat);
    for (i = 0; i < N_OUT; ++i) zero = zero && bits(flat[i]) == 0;
    cases++;
    if (status != expected || !zero || memcmp(&state, start, sizeof state) != 0) {
        failures++;
        printf("%s[%d] = %s: status %d (expected %d), outputs %s, state %s\n", what, index,
               value, status, expected, zero ? "zero" : "NOT zero",
               memcmp(&state, start, sizeof state) == 0 ? "unchanged" : "CHANGED");
    }
}

#ifdef ADAM_FIXED_PARAMS
/* The fixed-parameter build: a step from `changed` (`start` with its params record changed)
 * must give the status (>= 0), outputs and next state of a step from `start`, bit for bit,
 * and leave the record as it was. */
static void ignored(const char *what, int index, const char *value,
                    const adam_controller_state *changed, const adam_controller_state *start,
                    const adam_inputs *in)
{
    adam_controller_state a, b;
    adam_outputs out_a, out_b;
    int status_a, status_b;
    memcpy(&a, changed, sizeof a);
    memcpy(&b, start, sizeof b);
    status_a = adam_controller_step(&a, in, &out_a);
    status_b = adam_controller_step(&b, in, &out_b);
    cases++;
    if (status_a != status_b || status_a < 0 || memcmp(&out_a, &out_b, sizeof out_a) != 0 ||
            memcmp(&a, &b, offsetof(adam_controller_state, params)) != 0 ||
            memcmp(&a.params, &changed->params, sizeof a.params) != 0) {
        failures++;
        printf("%s[%d] = %s: status %d (unchanged record: %d), outputs or state differ\n",
               what, index, value, status_a, status_b);
    }
}
#endif

int main(void)
{
    const double bad[3] = {from_bits(UINT64_C(0x7ff8000000000000)),
                           from_bits(UINT64_C(0x7ff0000000000000)),
                           from_bits(UINT64_C(0xfff0000000000000))};
    const char *bad_names[3] = {"nan", "+inf", "-inf"};
    adam_controller_state start, state;
    adam_inputs good, in;
    adam_outputs out;
    double flat[N_IN > N_PARAM ? N_IN : N_PARAM];
    double outputs[N_OUT];
    int k, status;
    size_t i, j;

    adam_controller_init(&start);
    start.params.K_v[0] = start.params.K_v[1] = 32.0;
    start.params.K_p[0] = start.params.K_p[1] = 2.0;
    start.params.K_ti[0] = start.params.K_ti[1] = start.params.K_ti[2] = 1.0;
    start.params.K_fi = 0.1;
    for (k = 0; k < 5; ++k) {
        nominal_inputs(&good, k);
        status = adam_controller_step(&start, &good, &out);
        if (status < 0) {
            printf("nominal step %d: status %d\n", k, status);
            failures++;
        }
    }
    nominal_inputs(&good, 5);

    for (i = 0; i < N_IN; ++i) {
        for (j = 0; j < 3; ++j) {
            memcpy(flat, &good, sizeof good);
            flat[i] = bad[j];
            memcpy(&in, flat, sizeof in);
            refused("inputs", (int)i, bad_names[j], &start, &in, ADAM_STATUS_NOT_FINITE);
        }
    }
    for (i = 0; i < N_IN; ++i) flat[i] = bad[0];
    memcpy(&in, flat, sizeof in);
    refused("inputs", -1, "nan (all)", &start, &in, ADAM_STATUS_NOT_FINITE);

    for (i = 0; i < N_STATE; ++i) {
        double values[N_STATE];
        memcpy(&state, &start, sizeof state);
        memcpy(values, &state, sizeof values);
        values[i] = bad[0];
        memcpy(&state, values, sizeof values);
        refused("state", (int)i, bad_names[0], &state, &good, ADAM_STATUS_NOT_FINITE);
    }

    for (i = 0; i < N_PARAM; ++i) {
        for (j = 0; j < 3; ++j) {
            memcpy(&state, &start, sizeof state);
            memcpy(flat, &state.params, sizeof state.params);
            flat[i] = bad[j];
            memcpy(&state.params, flat, sizeof state.params);
#ifdef ADAM_FIXED_PARAMS
            ignored("params", (int)i, bad_names[j], &state, &start, &good);
#else
            refused("params", (int)i, bad_names[j], &state, &good, ADAM_STATUS_BAD_PARAMETER);
#endif
        }
    }

    memcpy(&state, &start, sizeof state);
    state.params.K_fp = 1e308;
#ifdef ADAM_FIXED_PARAMS
    ignored("params.K_fp", 0, "1e308", &state, &start, &good);
#else
    refused("params.K_fp", 0, "1e308 (overflow)", &state, &good, ADAM_STATUS_NOT_FINITE);
#endif

    memcpy(&state, &start, sizeof state);
    status = adam_controller_step(&state, &good, &out);
    memcpy(outputs, &out, sizeof outputs);
    for (i = 0; i < N_OUT; ++i) {
        if (!finite(outputs[i])) {
            printf("nominal output %d not finite\n", (int)i);
            failures++;
        }
    }
    printf("cases %d failures %d\n", cases, failures);
    printf("nominal %d", status);
    for (i = 0; i < N_OUT; ++i) printf(" %a", outputs[i]);
    printf("\n");
    return failures != 0;
}
