/* A stress harness for the emitted ADAM controller (generated/adam/c), built with
 * -fsanitize=address,undefined by tests/test_sanitizers.py.
 *
 * It steps the controller on SAMPLES inputs drawn with a fixed-seed PRNG: random postures,
 * near-singular ones (elbow stretched, arm along the wall normal, exactly singular), zeros,
 * inputs at their plausibility bounds, huge and tiny values (1e300, DBL_MAX, subnormals),
 * NaN and infinities, and parameter records with bad or extreme values. After every step it
 * checks the step's contract:
 *   - a bad parameter record gives ADAM_STATUS_BAD_PARAMETER, else a non-finite input
 *     ADAM_STATUS_NOT_FINITE, else an input beyond its bound ADAM_STATUS_IMPLAUSIBLE_INPUT;
 *   - a status >= 0 comes with finite outputs, commands within theta_dot_limit and a finite
 *     state with the integrators within integrator_limit;
 *   - a status < 0 comes with zero outputs and the state unchanged.
 * Built with -DADAM_FIXED_PARAMS the step ignores the parameter record: the contract is then
 * checked against the emitted parameters (the defaults), and no record is bad.
 * It also calls every model function (outputs must be finite for finite, plausible q).
 * Prints a summary line of status counts; exits 1 on the first broken contract.
 */
#include <float.h>
#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "adam_controller.h"

#define SAMPLES 10000
#define N_OUT (sizeof(adam_outputs) / sizeof(double))
#define N_STATE (sizeof(adam_controller_state) / sizeof(double))
#ifdef ADAM_FIXED_PARAMS /* the record is the caller's, unread: the integrators must be finite */
#define N_CHECKED_STATE (offsetof(adam_controller_state, params) / sizeof(double))
#else
#define N_CHECKED_STATE N_STATE
#endif
#define PI 3.14159265358979323846

static uint64_t rng = UINT64_C(0x2545F4914F6CDD1D);

static uint64_t next_u64(void) /* splitmix64 */
{
    uint64_t z = (rng += UINT64_C(0x9E3779B97F4A7C15));
    z = (z ^ (z >> 30)) * UINT64_C(0xBF58476D1CE4E5B9);
    z = (z ^ (z >> 27)) * UINT64_C(0x94D049BB133111EB);
    return z ^ (z >> 31);
}

static double uniform(double lo, double hi)
{
    return lo + (hi - lo) * ((double)(next_u64() >> 11) * (1.0 / 9007199254740992.0));
}

static int pick(int n)
{
    return (int)(next_u64() % (uint64_t)n);
}

static double special(void)
{
    const double values[] = {1e300, -1e300, DBL_MAX, -DBL_MAX, 1e-300, DBL_MIN / 4.0, 1e20,
                             -1e20, 0.0, -0.0, 1e154, NAN, INFINITY, -INFINITY};
    return values[pick((int)(sizeof(values) / sizeof(values[0])))];
}

static int failures = 0;

static void fail(int sample, const char *what, double value)
{
    if (failures < 10) {
        printf("sample %d: %s (%.17g)\n", sample, what, value);
    }
    failures++;
}

static int params_ok(const adam_params *p)
{
    const double positive[] = {
        p->period, p->Lambda[0], p->Lambda[1], p->Lambda[2], p->theta_dot_limit[0],
        p->theta_dot_limit[1], p->theta_dot_limit[2], p->integrator_limit[0],
        p->integrator_limit[1], p->integrator_limit[2], p->theta_limit[0], p->theta_limit[1],
        p->theta_limit[2], p->deflection_limit[0], p->deflection_limit[1],
        p->deflection_limit[2], p->deflection_limit[3], p->force_limit, p->reach_limit,
        p->singular_jacobian, p->singular_coupling};
    const double nonnegative[] = {p->K_tp[0], p->K_tp[1], p->K_tp[2], p->K_ti[0], p->K_ti[1],
                                  p->K_ti[2], p->K_fp, p->K_fi, p->K_v[0], p->K_v[1],
                                  p->K_p[0], p->K_p[1]};
    size_t i;
    for (i = 0; i < sizeof(positive) / sizeof(positive[0]); i++) {
        if (!(isfinite(positive[i]) && positive[i] > 0.0)) return 0;
    }
    for (i = 0; i < sizeof(nonnegative) / sizeof(nonnegative[0]); i++) {
        if (!(isfinite(nonnegative[i]) && nonnegative[i] >= 0.0)) return 0;
    }
    return 1;
}

static int inputs_finite(const adam_inputs *in)
{
    double flat[sizeof(adam_inputs) / sizeof(double)];
    size_t i;
    memcpy(flat, in, sizeof(flat));
    for (i = 0; i < sizeof(flat) / sizeof(flat[0]); i++) {
        if (!isfinite(flat[i])) return 0;
    }
    return 1;
}

static int inputs_plausible(const adam_inputs *in, const adam_params *p)
{
    int i;
    double r2 = 0.0;
    for (i = 0; i < ADAM_NJ; i++) {
        if (fabs(in->theta[i]) > p->theta_limit[i]) return 0;
    }
    for (i = 0; i < ADAM_NE; i++) {
        if (fabs(in->e[i]) > p->deflection_limit[i]) return 0;
    }
    if (fabs(in->f_n) > p->force_limit || fabs(in->f_d) > p->force_limit) return 0;
    for (i = 0; i < 3; i++) {
        if (fabs(in->p_d[i]) > p->reach_limit) return 0;
        r2 += in->p_d[i] * in->p_d[i];
    }
    return r2 <= p->reach_limit * p->reach_limit;
}

/* A posture of the given kind: theta (3) and e (4). */
static void posture(int kind, double theta[ADAM_NJ], double e[ADAM_NE])
{
    int i;
    const double scale = pick(5) == 0 ? 0.05 : 0.01;
    theta[0] = uniform(-PI, PI);
    theta[1] = uniform(-PI, PI);
    theta[2] = uniform(-PI, PI);
    for (i = 0; i < ADAM_NE; i++) e[i] = uniform(-scale, scale);
    switch (kind) {
    case 1: /* elbow stretched: j_theta loses rank */
        theta[2] = pick(4) == 0 ? 0.0 : uniform(-1e-3, 1e-3);
        break;
    case 2: /* arm along the wall normal: M21f ~ 0, and near the j_theta singularity */
        theta[1] = PI / 2 + uniform(-1e-3, 1e-3);
        theta[2] = uniform(-1e-3, 1e-3);
        break;
    case 3: /* exactly singular, undeflected */
        theta[1] = PI / 2;
        theta[2] = 0.0;
        for (i = 0; i < ADAM_NE; i++) e[i] = 0.0;
        break;
    case 4: /* zeros */
        theta[0] = theta[1] = theta[2] = 0.0;
        for (i = 0; i < ADAM_NE; i++) e[i] = 0.0;
        break;
    default:
        break;
    }
}

static void check_model_functions(int sample, const double q[ADAM_NQ],
                                  const adam_params *params, int expect_finite)
{
    double M[ADAM_NQ * ADAM_NQ], g[ADAM_NQ], p[3], J[3 * ADAM_NJ], K[ADAM_NFJ * ADAM_NFE];
    double theta[ADAM_NJ];
    int i;
    memcpy(theta, q, sizeof(theta));
    adam_mass_matrix(q, M);
    adam_gravity_vector(q, g);
    adam_end_effector_position(q, p);
    adam_joint_jacobian(q, J);
    adam_vibration_gain(theta, params, K);
    if (!expect_finite) return;
    for (i = 0; i < ADAM_NQ * ADAM_NQ; i++) if (!isfinite(M[i])) fail(sample, "M", M[i]);
    for (i = 0; i < ADAM_NQ; i++) if (!isfinite(g[i])) fail(sample, "g", g[i]);
    for (i = 0; i < 3; i++) if (!isfinite(p[i])) fail(sample, "p", p[i]);
    for (i = 0; i < 3 * ADAM_NJ; i++) if (!isfinite(J[i])) fail(sample, "J", J[i]);
    for (i = 0; i < ADAM_NFJ * ADAM_NFE; i++) if (!isfinite(K[i])) fail(sample, "K_ep", K[i]);
}

int main(void)
{
    adam_controller_state state, before;
    adam_params defaults;
    const adam_params *used;
    adam_inputs in;
    adam_outputs out;
    double flat_out[N_OUT], flat_state[N_STATE], flat_before[N_STATE];
    long counts[5] = {0, 0, 0, 0, 0}; /* >= 0, NOT_FINITE, BAD_PARAMETER, IMPLAUSIBLE, damped */
    int k;
    size_t i;

    adam_controller_init(&state);
    defaults = state.params;
    for (k = 0; k < SAMPLES; k++) {
        const int kind = k % 10;
        double q[ADAM_NQ], p[3];
        int status, expected;

        if (k % 500 == 0) adam_controller_init(&state); /* a fresh state now and then */
        state.params = defaults;
        posture(kind < 5 ? kind : pick(3), in.theta, in.e);
        memcpy(q, in.theta, sizeof(in.theta));
        memcpy(q + ADAM_NJ, in.e, sizeof(in.e));
        adam_end_effector_position(q, p);
        for (i = 0; i < 3; i++) in.p_d[i] = p[i] + uniform(-0.05, 0.05);
        in.f_n = uniform(0.0, 20.0);
        in.f_d = uniform(5.0, 15.0);
        if (kind == 4 && pick(2) == 0) {
            in.p_d[0] = in.p_d[1] = in.p_d[2] = in.f_n = in.f_d = 0.0;
        } else if (kind == 5) { /* at the bounds, either side */
            const double s = pick(2) ? 1.0 : -1.0;
            const double over = pick(3) == 0 ? 1.0 + 1e-12 : 1.0;
            switch (pick(4)) {
            case 0: in.theta[pick(ADAM_NJ)] = s * over * state.params.theta_limit[0]; break;
            case 1: {
                const int j = pick(ADAM_NE);
                in.e[j] = s * over * state.params.deflection_limit[j];
                break;
            }
            case 2: in.f_n = s * over * state.params.force_limit; break;
            default: {
                const double a = uniform(-PI, PI), b = uniform(-PI / 2, PI / 2);
                const double r = over * state.params.reach_limit;
                in.p_d[0] = r * cos(a) * cos(b);
                in.p_d[1] = r * sin(a) * cos(b);
                in.p_d[2] = r * sin(b);
                break;
            }
            }
        } else if (kind == 6 || kind == 7) { /* one special value in one input */
            double flat[sizeof(adam_inputs) / sizeof(double)];
            memcpy(flat, &in, sizeof(flat));
            flat[pick((int)(sizeof(flat) / sizeof(flat[0])))] = special();
            if (kind == 7) flat[pick((int)(sizeof(flat) / sizeof(flat[0])))] = special();
            memcpy(&in, flat, sizeof(flat));
        } else if (kind == 8 || kind == 9) { /* one special value in one parameter */
            double flat[sizeof(adam_params) / sizeof(double)];
            memcpy(flat, &state.params, sizeof(flat));
            flat[pick((int)(sizeof(flat) / sizeof(flat[0])))] =
                kind == 8 ? special() : uniform(-1.0, 1.0) * pow(10.0, uniform(-300, 300));
            memcpy(&state.params, flat, sizeof(flat));
        }

        before = state;
        memset(&out, 0xff, sizeof(out)); /* NaN patterns: every output must be written */
        status = adam_controller_step(&state, &in, &out);
        memcpy(flat_out, &out, sizeof(out));
        memcpy(flat_state, &state, sizeof(state));
        memcpy(flat_before, &before, sizeof(before));

#ifdef ADAM_FIXED_PARAMS
        used = &defaults; /* the fixed-parameter build computes with the emitted parameters */
#else
        used = &before.params;
#endif
        if (!params_ok(used)) expected = ADAM_STATUS_BAD_PARAMETER;
        else if (!inputs_finite(&in)) expected = ADAM_STATUS_NOT_FINITE;
        else if (!inputs_plausible(&in, used)) expected = ADAM_STATUS_IMPLAUSIBLE_INPUT;
        else expected = 0;
        if (expected < 0 && status != expected) fail(k, "wrong refusal status", status);
        if (expected == 0 && status < 0 && status != ADAM_STATUS_NOT_FINITE) {
            fail(k, "refused plausible inputs", status);
        }
        if (status >= 0) {
            for (i = 0; i < N_OUT; i++) {
                if (!isfinite(flat_out[i])) fail(k, "non-finite output with status >= 0",
                                                 flat_out[i]);
            }
            for (i = 0; i < N_CHECKED_STATE; i++) {
                if (!isfinite(flat_state[i])) fail(k, "non-finite state with status >= 0",
                                                   flat_state[i]);
            }
            for (i = 0; i < ADAM_NJ; i++) {
                if (fabs(out.theta_dot_com[i]) > used->theta_dot_limit[i]) {
                    fail(k, "command beyond theta_dot_limit", out.theta_dot_com[i]);
                }
            }
            for (i = 0; i < 3; i++) {
                if (fabs(state.I_p[i]) > used->integrator_limit[0]) {
                    fail(k, "I_p beyond its limit", state.I_p[i]);
                }
            }
            if (fabs(state.I_f) > used->integrator_limit[1]) {
                fail(k, "I_f beyond its limit", state.I_f);
            }
            counts[0]++;
            if (status & (ADAM_STATUS_JACOBIAN_DAMPED | ADAM_STATUS_COUPLING_DAMPED)) {
                counts[4]++;
            }
        } else {
            for (i = 0; i < N_OUT; i++) {
                if (flat_out[i] != 0.0) fail(k, "non-zero output with status < 0", flat_out[i]);
            }
            if (memcmp(flat_state, flat_before, sizeof(flat_state)) != 0) {
                fail(k, "state changed with status < 0", status);
            }
            counts[status == ADAM_STATUS_NOT_FINITE ? 1
                   : status == ADAM_STATUS_BAD_PARAMETER ? 2 : 3]++;
        }
        memcpy(q, in.theta, sizeof(in.theta));
        memcpy(q + ADAM_NJ, in.e, sizeof(in.e));
        check_model_functions(k, q, &state.params,
                              expected == 0 && kind < 6 && params_ok(&state.params));
    }
    printf("samples %d ok %ld damped %ld not_finite %ld bad_parameter %ld implausible %ld "
           "failures %d\n", SAMPLES, counts[0], counts[4], counts[1], counts[2], counts[3],
           failures);
    return failures == 0 ? 0 : 1;
}
