/* The C timing driver of benchmarks/emitted.py: @NAME@ placeholders are filled in by
   run_c() before compiling (the operating point, the gain K_v, the input step). */
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "adam_controller.h"
#include "adam_estimator.h"
#include "casadi_mass_matrix.h"

static volatile double sink;

static const double THETA0[3] = @THETA@;
static const double E0[4] = @E@;
static const double PD0[3] = @PD@;
static const double F_N0 = @FN@;
static const double F_D0 = @FD@;
static const double K_V = @KV@;
#define DELTA @DELTA@
static const double GAUGES0[ADAM_ESTIMATOR_NG] = @GAUGES@;

static double now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e9 + (double)ts.tv_nsec;
}

static void fresh(adam_controller_state *st, adam_inputs *in)
{
    int k;
    adam_controller_init(st);
    st->params.K_v[0] = K_V;
    st->params.K_v[1] = K_V;
    for (k = 0; k < 3; ++k) in->theta[k] = THETA0[k];
    for (k = 0; k < 4; ++k) in->e[k] = E0[k];
    for (k = 0; k < 3; ++k) in->p_d[k] = PD0[k];
    in->f_n = F_N0;
    in->f_d = F_D0;
}

/* the step's loop without the call: input changes and sink only */
static double time_overhead(long n)
{
    adam_controller_state st;
    adam_inputs in;
    long i;
    double t0;
    fresh(&st, &in);
    t0 = now_ns();
    for (i = 0; i < n; ++i) {
        const double d = DELTA * (double)(i & 1023);
        in.theta[0] = THETA0[0] + d;
        in.theta[1] = THETA0[1] - d;
        in.theta[2] = THETA0[2] + d;
        in.e[0] = E0[0] + 0.01 * d;
        in.e[1] = E0[1] + 0.01 * d;
        in.e[2] = E0[2] + 0.01 * d;
        in.e[3] = E0[3] + 0.01 * d;
        in.p_d[0] = PD0[0] + d;
        in.p_d[1] = PD0[1] + d;
        in.p_d[2] = PD0[2] + d;
        in.f_n = F_N0 + d;
        sink += in.theta[0] + in.e[3] + in.f_n;
    }
    return (now_ns() - t0) / (double)n;
}

/* the libm calls of the step alone, on independent arguments: sin and cos of its 7 angles
 * (gcc merges each pair into one sincos call) ... */
static double time_trig(long n)
{
    long i;
    int k;
    double t0 = now_ns();
    for (i = 0; i < n; ++i) {
        const double d = DELTA * (double)(i & 1023);
        double s = 0.0;
        for (k = 0; k < 3; ++k) s += sin(THETA0[k] + d) + cos(THETA0[k] + d);
        for (k = 0; k < 4; ++k) s += sin(4.0 * E0[k] + 0.04 * d) + cos(4.0 * E0[k] + 0.04 * d);
        sink += s;
    }
    return (now_ns() - t0) / (double)n;
}

/* ... and its 20 fmin/fmax, which -O2 leaves as calls (NaN and signed-zero semantics) */
static double time_minmax(long n)
{
    long i;
    int k;
    double t0 = now_ns();
    for (i = 0; i < n; ++i) {
        const double d = DELTA * (double)(i & 1023);
        double s = 0.0;
        for (k = 0; k < 10; ++k) s += fmin(F_D0 + k * d, 12.0) + fmax(F_N0 - k * d, -12.0);
        sink += s;
    }
    return (now_ns() - t0) / (double)n;
}

static double time_step(long n)
{
    adam_controller_state st;
    adam_inputs in;
    adam_outputs out;
    long i;
    double t0;
    fresh(&st, &in);
    t0 = now_ns();
    for (i = 0; i < n; ++i) {
        const double d = DELTA * (double)(i & 1023);
        int status;
        in.theta[0] = THETA0[0] + d;
        in.theta[1] = THETA0[1] - d;
        in.theta[2] = THETA0[2] + d;
        in.e[0] = E0[0] + 0.01 * d;
        in.e[1] = E0[1] + 0.01 * d;
        in.e[2] = E0[2] + 0.01 * d;
        in.e[3] = E0[3] + 0.01 * d;
        in.p_d[0] = PD0[0] + d;
        in.p_d[1] = PD0[1] + d;
        in.p_d[2] = PD0[2] + d;
        in.f_n = F_N0 + d;
        status = adam_controller_step(&st, &in, &out);
        sink += out.theta_dot_com[0] + out.theta_dot_com[1] + out.theta_dot_com[2]
            + (double)status;
    }
    return (now_ns() - t0) / (double)n;
}

static void set_readings(adam_estimator_inputs *r, double d)
{
    int k;
    for (k = 0; k < ADAM_ESTIMATOR_NG; ++k) r->gauges[k] = GAUGES0[k] + 0.001 * d;
    r->encoders[0] = THETA0[0] + d;
    r->encoders[1] = THETA0[1] - d;
    r->encoders[2] = THETA0[2] + d;
    r->force[0] = 0.1 * d;
    r->force[1] = F_N0 + d;
    r->force[2] = -0.1 * d;
}

/* the estimator alone, on changing readings */
static double time_estimator(long n)
{
    adam_estimator_state es;
    adam_estimator_inputs r;
    adam_estimator_outputs eo;
    long i;
    double t0;
    adam_estimator_init(&es);
    t0 = now_ns();
    for (i = 0; i < n; ++i) {
        int status;
        set_readings(&r, DELTA * (double)(i & 1023));
        status = adam_estimator_step(&es, &r, &eo);
        sink += eo.e[0] + eo.e[3] + eo.f_n + (double)status;
    }
    return (now_ns() - t0) / (double)n;
}

/* one sensed sample: the estimator, its estimate into the step */
static double time_sensed(long n)
{
    adam_estimator_state es;
    adam_estimator_inputs r;
    adam_estimator_outputs eo;
    adam_controller_state st;
    adam_inputs in;
    adam_outputs out;
    long i;
    int k;
    double t0;
    adam_estimator_init(&es);
    fresh(&st, &in);
    t0 = now_ns();
    for (i = 0; i < n; ++i) {
        const double d = DELTA * (double)(i & 1023);
        int status;
        set_readings(&r, d);
        status = adam_estimator_step(&es, &r, &eo);
        for (k = 0; k < 3; ++k) in.theta[k] = eo.theta[k];
        for (k = 0; k < 4; ++k) in.e[k] = eo.e[k];
        in.f_n = eo.f_n;
        in.p_d[0] = PD0[0] + d;
        status += adam_controller_step(&st, &in, &out);
        sink += out.theta_dot_com[0] + out.theta_dot_com[1] + out.theta_dot_com[2]
            + (double)status;
    }
    return (now_ns() - t0) / (double)n;
}

static void set_q(double q[7], double d)
{
    q[0] = THETA0[0] + d;
    q[1] = THETA0[1] - d;
    q[2] = THETA0[2] + d;
    q[3] = E0[0] + 0.01 * d;
    q[4] = E0[1] + 0.01 * d;
    q[5] = E0[2] + 0.01 * d;
    q[6] = E0[3] + 0.01 * d;
}

static double time_mass_matrix(long n)
{
    double q[7], M[49];
    long i;
    double t0 = now_ns();
    for (i = 0; i < n; ++i) {
        set_q(q, DELTA * (double)(i & 1023));
        adam_mass_matrix(q, M);
        sink += M[0] + M[24] + M[48];
    }
    return (now_ns() - t0) / (double)n;
}

typedef struct {
    const casadi_real **arg;
    casadi_real **res;
    casadi_int *iw;
    casadi_real *w;
    casadi_int nnz;
} casadi_work;

static casadi_work casadi_setup(void)
{
    casadi_work cw;
    casadi_int sz_arg, sz_res, sz_iw, sz_w;
    const casadi_int *sp = mass_matrix_sparsity_out(0);
    mass_matrix_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
    cw.arg = malloc(sizeof(*cw.arg) * (size_t)(sz_arg > 0 ? sz_arg : 1));
    cw.res = malloc(sizeof(*cw.res) * (size_t)(sz_res > 0 ? sz_res : 1));
    cw.iw = malloc(sizeof(*cw.iw) * (size_t)(sz_iw > 0 ? sz_iw : 1));
    cw.w = malloc(sizeof(*cw.w) * (size_t)(sz_w > 0 ? sz_w : 1));
    /* compressed column storage; colind[0] == 1 is CasADi's mark of a dense matrix */
    cw.nnz = sp[2] == 1 ? sp[0] * sp[1] : sp[2 + sp[1]];
    return cw;
}

static double time_casadi(long n)
{
    casadi_work cw = casadi_setup();
    double q[7], M[49];
    long i;
    double t0;
    cw.arg[0] = q;
    cw.res[0] = M;
    t0 = now_ns();
    for (i = 0; i < n; ++i) {
        set_q(q, DELTA * (double)(i & 1023));
        mass_matrix(cw.arg, cw.res, cw.iw, cw.w, 0);
        sink += M[0] + M[cw.nnz / 2] + M[cw.nnz - 1];
    }
    t0 = (now_ns() - t0) / (double)n;
    free(cw.arg);
    free(cw.res);
    free(cw.iw);
    free(cw.w);
    return t0;
}

static void check(void)
{
    adam_controller_state st;
    adam_inputs in;
    adam_outputs out;
    casadi_work cw = casadi_setup();
    const casadi_int *sp = mass_matrix_sparsity_out(0);
    double q[7], M[49], nz[49], dense[49];
    int status, k, c;
    fresh(&st, &in);
    status = adam_controller_step(&st, &in, &out);
    printf("check_step %d", status);
    for (k = 0; k < 3; ++k) printf(" %.17g", out.theta_dot_com[k]);
    printf("\n");
    set_q(q, 0.0);
    adam_mass_matrix(q, M);
    printf("check_M");
    for (k = 0; k < 49; ++k) printf(" %.17g", M[k]);
    printf("\n");
    cw.arg[0] = q;
    cw.res[0] = nz;
    mass_matrix(cw.arg, cw.res, cw.iw, cw.w, 0);
    memset(dense, 0, sizeof(dense));
    if (sp[2] == 1) {  /* dense, column-major */
        for (c = 0; c < 7; ++c)
            for (k = 0; k < 7; ++k)
                dense[k * 7 + c] = nz[c * 7 + k];
    } else {  /* column-compressed: colind at sp + 2, row indices after it */
        for (c = 0; c < sp[1]; ++c)
            for (k = (int)sp[2 + c]; k < (int)sp[3 + c]; ++k)
                dense[sp[3 + sp[1] + k] * 7 + c] = nz[k];
    }
    printf("check_casadi_M");
    for (k = 0; k < 49; ++k) printf(" %.17g", dense[k]);
    printf("\n");
    free(cw.arg);
    free(cw.res);
    free(cw.iw);
    free(cw.w);
}

int main(int argc, char **argv)
{
    long n = argc > 1 ? atol(argv[1]) : 1000000L;
    int repeat = argc > 2 ? atoi(argv[2]) : 5;
    int r;
    check();
    time_step(n / 10);  /* warm-up */
    time_mass_matrix(n / 10);
    time_casadi(n / 10);
    for (r = 0; r < repeat; ++r) {
        printf("overhead %.4f\n", time_overhead(n));
        printf("c_step %.4f\n", time_step(n));
        printf("c_estimator %.4f\n", time_estimator(n));
        printf("c_sensed %.4f\n", time_sensed(n));
        printf("trig %.4f\n", time_trig(n));
        printf("minmax %.4f\n", time_minmax(n));
        printf("c_mass_matrix %.4f\n", time_mass_matrix(n));
        printf("casadi_c_mass_matrix %.4f\n", time_casadi(n));
    }
    return 0;
}
