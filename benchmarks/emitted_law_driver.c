/* The C timing driver of benchmarks/emitted.py for the control law: the emitted step, built
   with MG_REAL double (generated/adam/c) or float (a --precision single emission), and, with
   WITH_CASADI, CasADi's code generation of the same law (modelgen.control.casadi_step, gains
   as constants). @NAME@ placeholders are filled in by run_law() before compiling. */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "adam_controller.h"
#ifdef WITH_CASADI
#include "casadi_law.h"
#endif

static volatile double sink;

static const double THETA0[3] = @THETA@;
static const double E0[4] = @E@;
static const double PD0[3] = @PD@;
static const double F_N0 = @FN@;
static const double F_D0 = @FD@;
static const double K_V = @KV@;
#define DELTA @DELTA@

static double now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e9 + (double)ts.tv_nsec;
}

/* the emitted step, its inputs changed every call as in emitted_driver.c */
static double time_step(long n, double check[3])
{
    adam_controller_state st;
    adam_inputs in;
    adam_outputs out;
    long i;
    int k;
    double t0;
    adam_controller_init(&st);
    st.params.K_v[0] = (MG_REAL)K_V;
    st.params.K_v[1] = (MG_REAL)K_V;
    for (k = 0; k < 4; ++k) in.e[k] = (MG_REAL)E0[k];
    in.f_d = (MG_REAL)F_D0;
    t0 = now_ns();
    for (i = 0; i < n; ++i) {
        const double d = DELTA * (double)(i & 1023);
        int status;
        in.theta[0] = (MG_REAL)(THETA0[0] + d);
        in.theta[1] = (MG_REAL)(THETA0[1] - d);
        in.theta[2] = (MG_REAL)(THETA0[2] + d);
        for (k = 0; k < 4; ++k) in.e[k] = (MG_REAL)(E0[k] + 0.01 * d);
        for (k = 0; k < 3; ++k) in.p_d[k] = (MG_REAL)(PD0[k] + d);
        in.f_n = (MG_REAL)(F_N0 + d);
        status = adam_controller_step(&st, &in, &out);
        sink += (double)out.theta_dot_com[0] + (double)out.theta_dot_com[1]
            + (double)out.theta_dot_com[2] + (double)status;
    }
    t0 = (now_ns() - t0) / (double)n;
    adam_controller_init(&st);
    st.params.K_v[0] = (MG_REAL)K_V;
    st.params.K_v[1] = (MG_REAL)K_V;
    for (k = 0; k < 3; ++k) in.theta[k] = (MG_REAL)THETA0[k];
    for (k = 0; k < 4; ++k) in.e[k] = (MG_REAL)E0[k];
    for (k = 0; k < 3; ++k) in.p_d[k] = (MG_REAL)PD0[k];
    in.f_n = (MG_REAL)F_N0;
    adam_controller_step(&st, &in, &out);
    for (k = 0; k < 3; ++k) check[k] = (double)out.theta_dot_com[k];
    return t0;
}

#ifdef WITH_CASADI
static double time_casadi(long n, double check[3])
{
    casadi_int sz_arg, sz_res, sz_iw, sz_w;
    const casadi_real **arg;
    casadi_real **res, *w;
    casadi_int *iw;
    double theta[3], e[4], p_d[3], f_n, f_d = F_D0, t = 0.0, I_p[3] = {0, 0, 0}, I_f = 0.0;
    double I_e[2] = {0, 0}, saturated = 0.0, u[3], nI_p[3], nI_f, nI_e[2], t0;
    long i;
    int k;
    adam_step_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
    arg = malloc(sizeof(*arg) * (size_t)(sz_arg > 10 ? sz_arg : 10));
    res = malloc(sizeof(*res) * (size_t)(sz_res > 4 ? sz_res : 4));
    iw = malloc(sizeof(*iw) * (size_t)(sz_iw > 0 ? sz_iw : 1));
    w = malloc(sizeof(*w) * (size_t)(sz_w > 0 ? sz_w : 1));
    arg[0] = theta; arg[1] = e; arg[2] = &f_n; arg[3] = p_d; arg[4] = &f_d; arg[5] = &t;
    arg[6] = I_p; arg[7] = &I_f; arg[8] = I_e; arg[9] = &saturated;
    res[0] = u; res[1] = nI_p; res[2] = &nI_f; res[3] = nI_e;
    t0 = now_ns();
    for (i = 0; i < n; ++i) {
        const double d = DELTA * (double)(i & 1023);
        theta[0] = THETA0[0] + d;
        theta[1] = THETA0[1] - d;
        theta[2] = THETA0[2] + d;
        for (k = 0; k < 4; ++k) e[k] = E0[k] + 0.01 * d;
        for (k = 0; k < 3; ++k) p_d[k] = PD0[k] + d;
        f_n = F_N0 + d;
        adam_step(arg, res, iw, w, 0);
        sink += u[0] + u[1] + u[2];
    }
    t0 = (now_ns() - t0) / (double)n;
    for (k = 0; k < 3; ++k) theta[k] = THETA0[k];
    for (k = 0; k < 4; ++k) e[k] = E0[k];
    for (k = 0; k < 3; ++k) p_d[k] = PD0[k];
    f_n = F_N0;
    adam_step(arg, res, iw, w, 0);
    for (k = 0; k < 3; ++k) check[k] = u[k];
    free(arg);
    free(res);
    free(iw);
    free(w);
    return t0;
}
#endif

int main(int argc, char **argv)
{
    long n = argc > 1 ? atol(argv[1]) : 1000000L;
    int repeat = argc > 2 ? atoi(argv[2]) : 5;
    int r;
    double check[3];
    time_step(n / 10, check);  /* warm-up */
#ifdef WITH_CASADI
    time_casadi(n / 10, check);
#endif
    for (r = 0; r < repeat; ++r) {
        printf("@NAME@ %.4f\n", time_step(n, check));
#ifdef WITH_CASADI
        printf("casadi_law %.4f\n", time_casadi(n, check));
#endif
    }
    time_step(1, check);
    printf("check_@NAME@ %.17g %.17g %.17g\n", check[0], check[1], check[2]);
#ifdef WITH_CASADI
    time_casadi(1, check);
    printf("check_casadi_law %.17g %.17g %.17g\n", check[0], check[1], check[2]);
#endif
    return 0;
}
