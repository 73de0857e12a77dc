/* Radau IIA: the plant's stiff integrator, compiled into each plant library (do not edit the
 * copy in a library's source; this file is modelgen/native/radau_iia.c).
 *
 * Radau IIA of order 5 (three-stage collocation at the Radau points, the method of Hairer and
 * Wanner's RADAU5): L-stable, stiffly accurate and of stage order 3, so a large step stays
 * accurate through the stiff velocity servo and the penalty wall, and a one-step method needs
 * no restart when the held command jumps at a sample instant (where a BDF code such as
 * CVODES starts again at order one with tiny steps). The simplified
 * Newton iterations solve one real and one complex linear system per iteration by dense LU
 * with partial pivoting, of size MG_NL (with MG_SECOND_ORDER, x = [q; v] with q' = v: the
 * systems are reduced to the velocities); the Jacobian is kept from step to step, and from
 * sample to sample, while Newton contracts well, and the factorisations while the step size
 * stays. Error estimate: the embedded formula of order 3 filtered through (gamma/h I - J)^-1;
 * step size control with Gustafsson's predictive controller; tolerances as RADAU5 takes them
 * (rtol about the global error: the local one is 0.1 rtol^(2/3); atol as given). The steps are
 * cut into equal pieces that land exactly on every output point.
 *
 * The plant is configured by a generated header (radau_iia_config.h, written by
 * modelgen.native.radau.config_header): its sizes (MG_NX states, the first MG_NQ the
 * coordinates, MG_NP parameters, MG_SECOND_ORDER), the work sizes of its generated functions
 * (MG_SZ_ARG, MG_SZ_RES, MG_SZ_IW, MG_SZ_W), the method's coefficients, the names of the
 * generated right-hand side MG_FN_RHS(x, p) -> dx/dt, its Jacobian MG_FN_JAC(x, p) ->
 * d(dx/dt)/dx (dense, column-major) and the sensing function MG_FN_SENSE(q, p) -> (position,
 * f_n), and the prefix MG_PREFIX of the entry points.
 *
 * Entry points (every one returns a status: 0 ok, 1 too many steps in one call, 2 step size
 * too small, 3 a state or derivative not finite, 4 a generated function failed, 5 a bad
 * argument; a failure never leaves a loop running):
 *   size_t <prefix>_memory_bytes(void)
 *   int <prefix>_setup(memory, rtol, atol, h_max, max_steps)
 *   int <prefix>_advance(memory, x0, p, period, n_out, x_out, stats)
 *   int <prefix>_rhs_at(memory, x, p, xdot)
 *   int <prefix>_jacobian_at(memory, x, p, jacobian)
 *   int <prefix>_sense_rows(memory, q, rows, p, positions, forces)
 */
#ifndef MG_RADAU_CONFIGURED
#include "radau_iia_config.h"
#endif
#include <math.h>
#include <stddef.h>
#include <string.h>

#ifndef casadi_real
#define casadi_real double
#endif
#ifndef casadi_int
#define casadi_int long long int
#endif

#define MG_CAT_(a, b) a##_##b
#define MG_CAT(a, b) MG_CAT_(a, b)
#define MG_ENTRY(name) MG_CAT(MG_PREFIX, name)  /* <prefix>_<name> */
#define MG_WORK(function) MG_CAT(function, work) /* a generated function's work sizes */

int MG_FN_RHS(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w,
              int mem);
int MG_FN_JAC(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w,
              int mem);
int MG_FN_SENSE(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w,
                int mem);
int MG_WORK(MG_FN_RHS)(casadi_int* sz_arg, casadi_int* sz_res, casadi_int* sz_iw,
                       casadi_int* sz_w);
int MG_WORK(MG_FN_JAC)(casadi_int* sz_arg, casadi_int* sz_res, casadi_int* sz_iw,
                       casadi_int* sz_w);
int MG_WORK(MG_FN_SENSE)(casadi_int* sz_arg, casadi_int* sz_res, casadi_int* sz_iw,
                         casadi_int* sz_w);

#define MG_NV (MG_NX - MG_NQ)
#define MG_NL (MG_SECOND_ORDER ? MG_NV : MG_NX)  /* size of the linear systems */
#define MG_NSTAT 7           /* steps, accepted, rejected, rhs, Jacobians, LU, Newton */
#define MG_NIT 7             /* most Newton iterations per step */
#define MG_SAFE 0.9          /* safety factor of the step size control */
#define MG_FACR 0.125        /* h_new / h <= 8 */
#define MG_FACL 5.0          /* h_new / h >= 0.2 */
#define MG_THET 0.001        /* Newton contraction up to which the Jacobian is kept */
#define MG_KEEP_H 1.2        /* h_new / h in [1, MG_KEEP_H]: keep h and the factorisations */
#define MG_UROUND 2.220446049250313e-16

enum { MG_OK = 0, MG_TOO_MANY_STEPS = 1, MG_STEP_TOO_SMALL = 2, MG_NOT_FINITE = 3,
       MG_FUNCTION_FAILED = 4, MG_BAD_ARGUMENT = 5 };
enum { MG_STEPS = 0, MG_ACCEPTED, MG_REJECTED, MG_RHS, MG_JACOBIANS, MG_FACTORISATIONS,
       MG_NEWTON };

/* The method: nodes c, the transformation T (T^-1 A^-1 T = [gamma 0 0; 0 alpha -beta;
 * 0 beta alpha] for the Radau IIA matrix A), the error estimate's weights dd. */
static const double mg_c1 = MG_C1;
static const double mg_c2 = MG_C2;
static const double mg_gamma = MG_GAMMA;
static const double mg_alpha = MG_ALPHA;
static const double mg_beta = MG_BETA;
static const double mg_dd[3] = MG_DD;
static const double mg_t[3][3] = MG_T;
static const double mg_ti[3][3] = MG_TI;

typedef struct {
    /* settings */
    double rtol, atol, h_max;
    long long max_steps;
    int configured;
    /* carried from call to call while each call starts where the last ended */
    int started, have_jacobian, need_jacobian, have_factors;
    double h, h_start, h_factored, h_accepted, err_accepted, faccon;
    double s1, sr, si, ir, ii;                  /* the shifts of the factorisations */
    long long accepted;
    double x_end[MG_NX];
    double jacobian[MG_NX * MG_NX];             /* column-major, as generated */
    double e1[MG_NL * MG_NL];                   /* LU of gamma/h I - J, row-major */
    double e2r[MG_NL * MG_NL], e2i[MG_NL * MG_NL]; /* LU of (alpha + i beta)/h I - J */
    int ip1[MG_NL], ip2[MG_NL];
    /* scratch of one call */
    double cont[3][MG_NX];                      /* collocation polynomial of the last step */
    double h_old;
    double y[MG_NX], f0[MG_NX], scal[MG_NX], f2[MG_NX], tmp[MG_NX];
    double z[3][MG_NX], w[3][MG_NX], f[3][MG_NX];
    /* work of the generated functions */
    const casadi_real* arg[MG_SZ_ARG + 1];
    casadi_real* res[MG_SZ_RES + 1];
    casadi_int iw[MG_SZ_IW + 1];
    casadi_real work[MG_SZ_W + 1];
} mg_memory;

static int mg_call(mg_memory* m, int which, const double* a0, const double* a1, double* r0,
                   double* r1)
{
    int failed;
    m->arg[0] = a0;
    m->arg[1] = a1;
    m->res[0] = r0;
    if (which == 2) m->res[1] = r1;
    if (which == 0) failed = MG_FN_RHS(m->arg, m->res, m->iw, m->work, 0);
    else if (which == 1) failed = MG_FN_JAC(m->arg, m->res, m->iw, m->work, 0);
    else failed = MG_FN_SENSE(m->arg, m->res, m->iw, m->work, 0);
    return failed ? MG_FUNCTION_FAILED : MG_OK;
}

static int mg_all_finite(const double* v, int count)
{
    for (int i = 0; i < count; ++i)
        if (!isfinite(v[i])) return 0;
    return 1;
}

/* LU with partial pivoting of a (MG_NL, MG_NL), row-major, in place; 1 if singular. */
static int mg_lu(double* a, int* ip)
{
    for (int k = 0; k < MG_NL; ++k) {
        int piv = k;
        double big = fabs(a[k * MG_NL + k]);
        for (int i = k + 1; i < MG_NL; ++i) {
            double v = fabs(a[i * MG_NL + k]);
            if (v > big) { big = v; piv = i; }
        }
        ip[k] = piv;
        if (!(big > 0.0) || !isfinite(big)) return 1;
        if (piv != k) {
            for (int j = 0; j < MG_NL; ++j) {
                double s = a[k * MG_NL + j];
                a[k * MG_NL + j] = a[piv * MG_NL + j];
                a[piv * MG_NL + j] = s;
            }
        }
        double inv = 1.0 / a[k * MG_NL + k];
        for (int i = k + 1; i < MG_NL; ++i) {
            double l = a[i * MG_NL + k] * inv;
            a[i * MG_NL + k] = l;
            if (l != 0.0)
                for (int j = k + 1; j < MG_NL; ++j) a[i * MG_NL + j] -= l * a[k * MG_NL + j];
        }
    }
    return 0;
}

static void mg_lu_solve(const double* a, const int* ip, double* b)
{
    for (int k = 0; k < MG_NL; ++k) {
        int p = ip[k];
        if (p != k) { double s = b[k]; b[k] = b[p]; b[p] = s; }
    }
    for (int i = 1; i < MG_NL; ++i) {
        double s = b[i];
        for (int j = 0; j < i; ++j) s -= a[i * MG_NL + j] * b[j];
        b[i] = s;
    }
    for (int i = MG_NL - 1; i >= 0; --i) {
        double s = b[i];
        for (int j = i + 1; j < MG_NL; ++j) s -= a[i * MG_NL + j] * b[j];
        b[i] = s / a[i * MG_NL + i];
    }
}

/* The same for a complex matrix (real part ar, imaginary part ai). */
static int mg_lu_complex(double* ar, double* ai, int* ip)
{
    for (int k = 0; k < MG_NL; ++k) {
        int piv = k;
        double big = fabs(ar[k * MG_NL + k]) + fabs(ai[k * MG_NL + k]);
        for (int i = k + 1; i < MG_NL; ++i) {
            double v = fabs(ar[i * MG_NL + k]) + fabs(ai[i * MG_NL + k]);
            if (v > big) { big = v; piv = i; }
        }
        ip[k] = piv;
        if (!(big > 0.0) || !isfinite(big)) return 1;
        if (piv != k) {
            for (int j = 0; j < MG_NL; ++j) {
                double s = ar[k * MG_NL + j];
                ar[k * MG_NL + j] = ar[piv * MG_NL + j];
                ar[piv * MG_NL + j] = s;
                s = ai[k * MG_NL + j];
                ai[k * MG_NL + j] = ai[piv * MG_NL + j];
                ai[piv * MG_NL + j] = s;
            }
        }
        double pr = ar[k * MG_NL + k], pi = ai[k * MG_NL + k];
        double den = pr * pr + pi * pi;
        double invr = pr / den, invi = -pi / den;
        for (int i = k + 1; i < MG_NL; ++i) {
            double xr = ar[i * MG_NL + k], xi = ai[i * MG_NL + k];
            double lr = xr * invr - xi * invi, li = xr * invi + xi * invr;
            ar[i * MG_NL + k] = lr;
            ai[i * MG_NL + k] = li;
            if (lr != 0.0 || li != 0.0) {
                for (int j = k + 1; j < MG_NL; ++j) {
                    double ur = ar[k * MG_NL + j], ui = ai[k * MG_NL + j];
                    ar[i * MG_NL + j] -= lr * ur - li * ui;
                    ai[i * MG_NL + j] -= lr * ui + li * ur;
                }
            }
        }
    }
    return 0;
}

static void mg_lu_solve_complex(const double* ar, const double* ai, const int* ip, double* br,
                                double* bi)
{
    for (int k = 0; k < MG_NL; ++k) {
        int p = ip[k];
        if (p != k) {
            double s = br[k]; br[k] = br[p]; br[p] = s;
            s = bi[k]; bi[k] = bi[p]; bi[p] = s;
        }
    }
    for (int i = 1; i < MG_NL; ++i) {
        double sr = br[i], si = bi[i];
        for (int j = 0; j < i; ++j) {
            double lr = ar[i * MG_NL + j], li = ai[i * MG_NL + j];
            sr -= lr * br[j] - li * bi[j];
            si -= lr * bi[j] + li * br[j];
        }
        br[i] = sr;
        bi[i] = si;
    }
    for (int i = MG_NL - 1; i >= 0; --i) {
        double sr = br[i], si = bi[i];
        for (int j = i + 1; j < MG_NL; ++j) {
            double ur = ar[i * MG_NL + j], ui = ai[i * MG_NL + j];
            sr -= ur * br[j] - ui * bi[j];
            si -= ur * bi[j] + ui * br[j];
        }
        double dr = ar[i * MG_NL + i], di = ai[i * MG_NL + i];
        double den = dr * dr + di * di;
        br[i] = (sr * dr + si * di) / den;
        bi[i] = (si * dr - sr * di) / den;
    }
}

/* Factorise the Newton matrices gamma/h I - J and (alpha + i beta)/h I - J for the step h;
 * 1 if either is singular. For a second-order system (x = [q; v], q' = v: J = [0 I; A B]) the
 * systems are reduced to the velocities: (s I - B - A / s) dv = r_v + A r_q / s,
 * dq = (r_q + dv) / s, for s = gamma/h and s = (alpha + i beta)/h. */
static int mg_factor(mg_memory* m, double h)
{
    double s1 = mg_gamma / h, sr = mg_alpha / h, si = mg_beta / h;
    double den = sr * sr + si * si, ir = sr / den, ii = -si / den;  /* 1/s of the pair */
    m->s1 = s1;
    m->sr = sr;
    m->si = si;
    m->ir = ir;
    m->ii = ii;
    for (int i = 0; i < MG_NL; ++i) {
        for (int j = 0; j < MG_NL; ++j) {
            double diagonal = i == j ? 1.0 : 0.0;
#if MG_SECOND_ORDER
            double a = m->jacobian[j * MG_NX + MG_NQ + i];            /* d v'_i / d q_j */
            double b = m->jacobian[(MG_NQ + j) * MG_NX + MG_NQ + i];  /* d v'_i / d v_j */
            m->e1[i * MG_NL + j] = s1 * diagonal - b - a / s1;
            m->e2r[i * MG_NL + j] = sr * diagonal - b - a * ir;
            m->e2i[i * MG_NL + j] = si * diagonal - a * ii;
#else
            double minus_j = -m->jacobian[j * MG_NX + i];
            m->e1[i * MG_NL + j] = minus_j + s1 * diagonal;
            m->e2r[i * MG_NL + j] = minus_j + sr * diagonal;
            m->e2i[i * MG_NL + j] = si * diagonal;
#endif
        }
    }
    return mg_lu(m->e1, m->ip1) || mg_lu_complex(m->e2r, m->e2i, m->ip2);
}

/* Solve (gamma/h I - J) x = b in place (b: MG_NX). */
static void mg_solve1(mg_memory* m, double* b)
{
#if MG_SECOND_ORDER
    double* bv = b + MG_NQ;
    for (int i = 0; i < MG_NV; ++i) {
        double s = 0.0;
        for (int j = 0; j < MG_NQ; ++j) s += m->jacobian[j * MG_NX + MG_NQ + i] * b[j];
        bv[i] += s / m->s1;
    }
    mg_lu_solve(m->e1, m->ip1, bv);
    for (int j = 0; j < MG_NQ; ++j) b[j] = (b[j] + bv[j]) / m->s1;
#else
    mg_lu_solve(m->e1, m->ip1, b);
#endif
}

/* Solve ((alpha + i beta)/h I - J) (xr + i xi) = br + i bi in place (MG_NX each). */
static void mg_solve2(mg_memory* m, double* br, double* bi)
{
#if MG_SECOND_ORDER
    double *vr = br + MG_NQ, *vi = bi + MG_NQ;
    for (int i = 0; i < MG_NV; ++i) {
        double cr = 0.0, ci = 0.0;
        for (int j = 0; j < MG_NQ; ++j) {
            double a = m->jacobian[j * MG_NX + MG_NQ + i];
            cr += a * (br[j] * m->ir - bi[j] * m->ii);
            ci += a * (br[j] * m->ii + bi[j] * m->ir);
        }
        vr[i] += cr;
        vi[i] += ci;
    }
    mg_lu_solve_complex(m->e2r, m->e2i, m->ip2, vr, vi);
    for (int j = 0; j < MG_NQ; ++j) {
        double xr = br[j] + vr[j], xi = bi[j] + vi[j];
        br[j] = xr * m->ir - xi * m->ii;
        bi[j] = xr * m->ii + xi * m->ir;
    }
#else
    mg_lu_solve_complex(m->e2r, m->e2i, m->ip2, br, bi);
#endif
}

static double mg_norm(const double* v, const double* scal)
{
    double sum = 0.0;
    for (int i = 0; i < MG_NX; ++i) {
        double r = v[i] / scal[i];
        sum += r * r;
    }
    return sqrt(sum / MG_NX);
}

static void mg_scale(mg_memory* m)
{
    for (int i = 0; i < MG_NX; ++i) m->scal[i] = m->atol + m->rtol * fabs(m->y[i]);
}

size_t MG_ENTRY(memory_bytes)(void)
{
    return sizeof(mg_memory);
}

int MG_ENTRY(setup)(void* memory, double rtol, double atol, double h_max,
                       long long max_steps)
{
    mg_memory* m = (mg_memory*)memory;
    casadi_int sz_arg, sz_res, sz_iw, sz_w;
    if (!m) return MG_BAD_ARGUMENT;
    memset(m, 0, sizeof(mg_memory));
    if (!(rtol > 0.0 && rtol < 1.0) || !(atol > 0.0) || !isfinite(atol) || isnan(h_max)
        || max_steps < 1)
        return MG_BAD_ARGUMENT;
    if (MG_WORK(MG_FN_RHS)(&sz_arg, &sz_res, &sz_iw, &sz_w) || sz_arg > MG_SZ_ARG
        || sz_res > MG_SZ_RES || sz_iw > MG_SZ_IW || sz_w > MG_SZ_W)
        return MG_BAD_ARGUMENT;
    if (MG_WORK(MG_FN_JAC)(&sz_arg, &sz_res, &sz_iw, &sz_w) || sz_arg > MG_SZ_ARG
        || sz_res > MG_SZ_RES || sz_iw > MG_SZ_IW || sz_w > MG_SZ_W)
        return MG_BAD_ARGUMENT;
    if (MG_WORK(MG_FN_SENSE)(&sz_arg, &sz_res, &sz_iw, &sz_w) || sz_arg > MG_SZ_ARG
        || sz_res > MG_SZ_RES || sz_iw > MG_SZ_IW || sz_w > MG_SZ_W)
        return MG_BAD_ARGUMENT;
    /* the tolerances of the local error (RADAU5's transformation): the given ones are about
     * the global error */
    m->rtol = 0.1 * pow(rtol, 2.0 / 3.0);
    m->atol = atol;
    m->h_max = h_max > 0.0 ? h_max : INFINITY;
    m->max_steps = max_steps;
    m->configured = 1;
    return MG_OK;
}

int MG_ENTRY(rhs_at)(void* memory, const double* x, const double* p, double* xdot)
{
    mg_memory* m = (mg_memory*)memory;
    if (!m || !m->configured || !x || !p || !xdot) return MG_BAD_ARGUMENT;
    return mg_call(m, 0, x, p, xdot, NULL);
}

int MG_ENTRY(jacobian_at)(void* memory, const double* x, const double* p, double* jacobian)
{
    mg_memory* m = (mg_memory*)memory;
    if (!m || !m->configured || !x || !p || !jacobian) return MG_BAD_ARGUMENT;
    return mg_call(m, 1, x, p, jacobian, NULL);
}

int MG_ENTRY(sense_rows)(void* memory, const double* q, int rows, const double* p,
                            double* positions, double* forces)
{
    mg_memory* m = (mg_memory*)memory;
    if (!m || !m->configured || !q || !p || !positions || !forces || rows < 0)
        return MG_BAD_ARGUMENT;
    for (int k = 0; k < rows; ++k) {
        int status = mg_call(m, 2, q + (size_t)k * MG_NQ, p, positions + (size_t)k * 3,
                             forces + k);
        if (status) return status;
    }
    return MG_OK;
}

/* Integrate dx/dt = f(x, p) from x0 over [0, period], p held; x_out (n_out, MG_NX) receives
 * the states at period (k + 1) / n_out, k = 0 .. n_out - 1; stats (MG_NSTAT) is added to. */
int MG_ENTRY(advance)(void* memory, const double* x0, const double* p, double period,
                         int n_out, double* x_out, double* stats)
{
    enum { CONVERGED, SLOW, DIVERGED };
    mg_memory* m = (mg_memory*)memory;
    int status, k = 0, first = 1, reject = 0, jacobian_fresh = 0, not_finite = 0;
    long long attempts = 0;
    double t = 0.0, h, target, fnewt, h_min;
    if (!m || !m->configured || !x0 || !p || !x_out || !stats) return MG_BAD_ARGUMENT;
    if (!(period > 0.0) || !isfinite(period) || n_out < 1) return MG_BAD_ARGUMENT;
    if (!mg_all_finite(x0, MG_NX) || !mg_all_finite(p, MG_NP)) return MG_NOT_FINITE;

    /* a call that starts where the last one ended continues it (step size, Jacobian,
     * factorisations); any other starts afresh, so a run does not depend on earlier runs */
    int continuing = m->started;
    for (int i = 0; i < MG_NQ && continuing; ++i)
        if (x0[i] != m->x_end[i]) continuing = 0;
    if (!continuing) {
        m->have_jacobian = m->have_factors = 0;
        m->need_jacobian = 1;
        m->h = m->h_start = 0.0;
        m->accepted = 0;
        m->faccon = 1.0;
    }
    m->started = 0;  /* until this call ends well */

    memcpy(m->y, x0, sizeof(m->y));
    status = mg_call(m, 0, m->y, p, m->f0, NULL);
    stats[MG_RHS] += 1;
    if (status) return status;
    if (!mg_all_finite(m->f0, MG_NX)) return MG_NOT_FINITE;
    mg_scale(m);
    fnewt = fmax(10.0 * MG_UROUND / m->rtol, fmin(0.03, sqrt(m->rtol)));
    h_min = 1e-12 * period;
    /* the step carried over, at most what the first step of the last call could have been:
     * the jump of the command starts a transient each call */
    h = m->h > 0.0 ? m->h : 1e-4 * period / n_out;
    if (m->h_start > 0.0) h = fmin(h, m->h_start);
    h = fmin(h, m->h_max);
    target = n_out == 1 ? period : period / n_out;

    for (;;) {
        double hs, remaining, theta, dyno, dynold = 1.0, thqold = 1.0, err, fac, quot, h_new;
        int lands = 0, newt = 0, outcome = DIVERGED;
        if (attempts >= m->max_steps) return MG_TOO_MANY_STEPS;
        if (!(h >= h_min)) return not_finite ? MG_NOT_FINITE : MG_STEP_TOO_SMALL;
        ++attempts;
        stats[MG_STEPS] += 1;
        /* equal steps of at most h that land exactly on the output point (h kept, they stay
         * equal: the factorisations are kept) */
        remaining = target - t;
        {
            double pieces = ceil(remaining / h - 1e-9);
            if (pieces <= 1.0) { hs = remaining; lands = 1; }
            else hs = remaining / pieces;
        }

        if (m->need_jacobian || !m->have_jacobian) {
            status = mg_call(m, 1, m->y, p, m->jacobian, NULL);
            stats[MG_JACOBIANS] += 1;
            if (status) return status;
            if (!mg_all_finite(m->jacobian, MG_NX * MG_NX)) return MG_NOT_FINITE;
            m->have_jacobian = 1;
            m->need_jacobian = 0;
            m->have_factors = 0;
            jacobian_fresh = 1;
        }
        if (!m->have_factors || fabs(hs - m->h_factored) > 1e-9 * hs) {
            stats[MG_FACTORISATIONS] += 1;
            if (mg_factor(m, hs)) {
                m->have_factors = 0;
                h = 0.5 * hs;
                reject = 1;
                stats[MG_REJECTED] += 1;
                continue;
            }
            m->have_factors = 1;
            m->h_factored = hs;
        }

        /* starting values: zero at the first step of a call (the command has just jumped),
         * else the last step's collocation polynomial extrapolated */
        if (first) {
            memset(m->z, 0, sizeof(m->z));
            memset(m->w, 0, sizeof(m->w));
        } else {
            double c3q = hs / m->h_old, c1q = mg_c1 * c3q, c2q = mg_c2 * c3q;
            double c1m1 = mg_c1 - 1.0, c2m1 = mg_c2 - 1.0;
            for (int i = 0; i < MG_NX; ++i) {
                double ak1 = m->cont[0][i], ak2 = m->cont[1][i], ak3 = m->cont[2][i];
                m->z[0][i] = c1q * (ak1 + (c1q - c2m1) * (ak2 + (c1q - c1m1) * ak3));
                m->z[1][i] = c2q * (ak1 + (c2q - c2m1) * (ak2 + (c2q - c1m1) * ak3));
                m->z[2][i] = c3q * (ak1 + (c3q - c2m1) * (ak2 + (c3q - c1m1) * ak3));
            }
            for (int s = 0; s < 3; ++s)
                for (int i = 0; i < MG_NX; ++i)
                    m->w[s][i] = mg_ti[s][0] * m->z[0][i] + mg_ti[s][1] * m->z[1][i]
                        + mg_ti[s][2] * m->z[2][i];
        }

        /* simplified Newton iterations */
        {
            double fac1 = mg_gamma / hs, alphn = mg_alpha / hs, betan = mg_beta / hs;
            m->faccon = pow(fmax(m->faccon, MG_UROUND), 0.8);
            theta = MG_THET;
            for (;;) {
                if (newt >= MG_NIT) { outcome = DIVERGED; break; }
                for (int s = 0; s < 3; ++s) {
                    for (int i = 0; i < MG_NX; ++i) m->tmp[i] = m->y[i] + m->z[s][i];
                    status = mg_call(m, 0, m->tmp, p, m->f[s], NULL);
                    stats[MG_RHS] += 1;
                    if (status) return status;
                }
                for (int i = 0; i < MG_NX; ++i) {
                    double a1 = m->f[0][i], a2 = m->f[1][i], a3 = m->f[2][i];
                    double w1 = m->w[0][i], w2 = m->w[1][i], w3 = m->w[2][i];
                    m->f[0][i] = mg_ti[0][0] * a1 + mg_ti[0][1] * a2 + mg_ti[0][2] * a3
                        - fac1 * w1;
                    m->f[1][i] = mg_ti[1][0] * a1 + mg_ti[1][1] * a2 + mg_ti[1][2] * a3
                        - alphn * w2 + betan * w3;
                    m->f[2][i] = mg_ti[2][0] * a1 + mg_ti[2][1] * a2 + mg_ti[2][2] * a3
                        - betan * w2 - alphn * w3;
                }
                mg_solve1(m, m->f[0]);
                mg_solve2(m, m->f[1], m->f[2]);
                ++newt;
                stats[MG_NEWTON] += 1;
                {
                    double sum = 0.0;
                    for (int s = 0; s < 3; ++s)
                        for (int i = 0; i < MG_NX; ++i) {
                            double r = m->f[s][i] / m->scal[i];
                            sum += r * r;
                        }
                    dyno = sqrt(sum / (3 * MG_NX));
                }
                if (!isfinite(dyno)) { not_finite = 1; outcome = DIVERGED; break; }
                if (newt > 1 && newt < MG_NIT) {
                    double thq = dyno / dynold;
                    theta = newt == 2 ? thq : sqrt(thq * thqold);
                    thqold = thq;
                    if (theta < 0.99) {
                        double dyth;
                        m->faccon = theta / (1.0 - theta);
                        dyth = m->faccon * dyno * pow(theta, MG_NIT - 1 - newt) / fnewt;
                        if (dyth >= 1.0) {  /* too slow to converge in MG_NIT: a shorter step */
                            double qnewt = fmax(1e-4, fmin(20.0, dyth));
                            h = 0.8 * pow(qnewt, -1.0 / (4.0 + MG_NIT - 1 - newt)) * hs;
                            outcome = SLOW;
                            break;
                        }
                    } else {
                        outcome = DIVERGED;
                        break;
                    }
                }
                dynold = fmax(dyno, MG_UROUND);
                for (int s = 0; s < 3; ++s)
                    for (int i = 0; i < MG_NX; ++i) m->w[s][i] += m->f[s][i];
                for (int s = 0; s < 3; ++s)
                    for (int i = 0; i < MG_NX; ++i)
                        m->z[s][i] = mg_t[s][0] * m->w[0][i] + mg_t[s][1] * m->w[1][i]
                            + mg_t[s][2] * m->w[2][i];
                if (m->faccon * dyno <= fnewt) { outcome = CONVERGED; break; }
            }
        }
        if (outcome != CONVERGED) {
            if (outcome == DIVERGED) h = 0.5 * hs;
            reject = 1;
            stats[MG_REJECTED] += 1;
            if (!jacobian_fresh) m->need_jacobian = 1;
            continue;
        }

        /* the error estimate */
        for (int i = 0; i < MG_NX; ++i) {
            m->f2[i] = (mg_dd[0] * m->z[0][i] + mg_dd[1] * m->z[1][i] + mg_dd[2] * m->z[2][i])
                / hs;
            m->tmp[i] = m->f2[i] + m->f0[i];
        }
        mg_solve1(m, m->tmp);
        err = fmax(mg_norm(m->tmp, m->scal), 1e-10);
        if (err >= 1.0 && (first || reject)) {
            for (int i = 0; i < MG_NX; ++i) m->tmp[i] += m->y[i];
            status = mg_call(m, 0, m->tmp, p, m->f[0], NULL);
            stats[MG_RHS] += 1;
            if (status) return status;
            for (int i = 0; i < MG_NX; ++i) m->tmp[i] = m->f[0][i] + m->f2[i];
            mg_solve1(m, m->tmp);
            err = fmax(mg_norm(m->tmp, m->scal), 1e-10);
        }
        if (!isfinite(err)) {
            not_finite = 1;
            h = 0.5 * hs;
            reject = 1;
            stats[MG_REJECTED] += 1;
            if (!jacobian_fresh) m->need_jacobian = 1;
            continue;
        }
        fac = fmin(MG_SAFE, MG_SAFE * (1 + 2 * MG_NIT) / (newt + 2 * MG_NIT));
        quot = fmax(MG_FACR, fmin(MG_FACL, pow(err, 0.25) / fac));
        h_new = hs / quot;
        if (err >= 1.0) {  /* rejected; a new Jacobian only if Newton contracted poorly */
            h = (first && m->accepted == 0) ? 0.1 * hs : h_new;
            reject = 1;
            stats[MG_REJECTED] += 1;
            if (!jacobian_fresh && theta > MG_THET) m->need_jacobian = 1;
            continue;
        }

        /* accepted */
        stats[MG_ACCEPTED] += 1;
        if (first) m->h_start = hs * fac / pow(err, 0.25);  /* what the error allowed */
        if (m->accepted >= 1) {  /* Gustafsson's predictive controller */
            double facgus = (m->h_accepted / hs) * pow(err * err / m->err_accepted, 0.25)
                / MG_SAFE;
            facgus = fmax(MG_FACR, fmin(MG_FACL, facgus));
            quot = fmax(quot, facgus);
            h_new = hs / quot;
        }
        m->h_accepted = hs;
        m->err_accepted = fmax(1e-2, err);
        ++m->accepted;
        {
            double c1m1 = mg_c1 - 1.0, c2m1 = mg_c2 - 1.0, c1mc2 = mg_c1 - mg_c2;
            for (int i = 0; i < MG_NX; ++i) {
                double z1 = m->z[0][i], z2 = m->z[1][i], z3 = m->z[2][i];
                double ak = (z1 - z2) / c1mc2, acont3 = (ak - z1 / mg_c1) / mg_c2;
                m->y[i] += z3;
                m->cont[0][i] = (z2 - z3) / c2m1;
                m->cont[1][i] = (ak - m->cont[0][i]) / c1m1;
                m->cont[2][i] = m->cont[1][i] - acont3;
            }
        }
        m->h_old = hs;
        t = lands ? target : t + hs;
        jacobian_fresh = 0;
        first = 0;
        m->need_jacobian = theta > MG_THET;
        h_new = fmin(h_new, m->h_max);
        if (reject) h_new = fmin(h_new, hs);
        reject = 0;
        if (!lands && !m->need_jacobian && h_new >= hs && h_new <= MG_KEEP_H * hs) h = hs;
        else h = h_new;
        if (!mg_all_finite(m->y, MG_NX)) return MG_NOT_FINITE;
        if (lands) {
            memcpy(x_out + (size_t)k * MG_NX, m->y, sizeof(m->y));
            if (++k == n_out) break;
            target = k + 1 == n_out ? period : period * (k + 1) / n_out;
        }
        status = mg_call(m, 0, m->y, p, m->f0, NULL);
        stats[MG_RHS] += 1;
        if (status) return status;
        if (!mg_all_finite(m->f0, MG_NX)) return MG_NOT_FINITE;
        mg_scale(m);
    }
    m->h = h;
    memcpy(m->x_end, m->y, sizeof(m->y));
    m->started = 1;
    return MG_OK;
}
