/*
 * Dense primal-dual interior-point method for small LMI problems (part of lurempc)
 *
 *     minimise c'z  subject to  F_b(z) = F_b0 + sum_j z_j F_bj  >= 0,  b = 0..nb-1,
 *
 * written for the SDP (33) of Theorem 3 (robust LMI-based NMPC) after the exact
 * preconditioning of lurempc/control/_blocks33.py. Dual: maximise -sum_b tr(F_b0 Z_b)
 * s.t. sum_b tr(F_bj Z_b) = c_j, Z_b >= 0.
 *
 * Infeasible-start path following, HKM direction, Mehrotra predictor-corrector:
 *   r_P = F(z) - S,   mu = sum_b tr(S_b Z_b) / nu,
 *   M_ij = sum_b tr(F_bi Z_b F_bj S_b^-1) = sum_b <G_bi, G_bj>,  G_bj = R_b' F_bj Li_b'
 *          (Z_b = R_b R_b', S_b^-1 = Li_b' Li_b: M is a Gram matrix, symmetric PSD),
 *   M dz = -c + sum_b tr(F_b. Q_b),  Q_b = s mu S^-1 - C_b - Z r_P S^-1,
 *   C_b = dZa dSa S^-1 (corrector only),  dS = r_P + sum_j dz_j F_j,
 *   dZ = sym(s mu S^-1 - Z - C_b - Z dS S^-1).
 * Step lengths: smallest eigenvalue of Li dS Li' (Householder tridiagonalisation and
 * Sturm bisection).
 *
 * Every iterate after the first full primal step (alpha_P = 1) satisfies F(z) = S > 0
 * up to rounding: a feasible point of the SDP whatever the final status. The caller
 * verifies the returned z independently in any case.
 *
 * Matrices are dense, symmetric, row-major. Three allocations per call (work space and
 * the sparse lists of the F_bj), all freed before returning; no global state, so calls
 * from several threads on separate data are safe.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

typedef struct {
    int max_iter;
    double tol_gap;     /* relative duality gap |c'z - d| / (1 + |c'z|) */
    double tol_pfeas;   /* max |r_P| / (1 + max |F0|) */
    double tol_dfeas;   /* max |c - A*(Z)| / (1 + max |c|) */
    double step_frac;   /* fraction of the distance to the boundary, e.g. 0.95 */
    double time_limit;  /* seconds (CLOCK_MONOTONIC) from entry; <= 0: none. The IPM stops before
                         * an iteration that would end past it, judged by the longest iteration
                         * so far (iter_time before the first one is measured) */
    double init_scale;  /* S0 = Z0 = init_scale * I when no start is given; Z0 = init_scale * I always */
    int use_start;      /* 1: start from z (S0 = F(z), shifted where it is not safely > 0) */
    double iter_time;   /* estimate of one iteration's duration (s) used before the first is measured */
} ipm_settings;

typedef struct {
    int status;         /* 0 solved, 1 max_iter, 2 time limit, 3 numerical failure, 4 diverging */
    int iterations;
    int feasible_since; /* first iteration with r_P <= tol_pfeas (-1: never) */
    double pobj, dobj, gap, pinf, dinf, mu;
    double best_feasible_obj; /* c'z of the returned z if it is primal feasible, else inf */
    double elapsed;     /* seconds spent in ipm_solve */
} ipm_info;

#define KMAX 64  /* largest block (stack arrays of min_eig); ipm_limits() reports it */
#define BMAX 256 /* most blocks */

void ipm_limits(int *kmax, int *bmax) { *kmax = KMAX; *bmax = BMAX; }

static double now_s(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* Cholesky A = L L' in place (lower; upper zeroed). 0 on success. */
static int chol(double *A, int k) {
    for (int j = 0; j < k; j++) {
        double d = A[j * k + j];
        for (int p = 0; p < j; p++) d -= A[j * k + p] * A[j * k + p];
        if (!(d > 0.0)) return 1;
        d = sqrt(d);
        A[j * k + j] = d;
        for (int i = j + 1; i < k; i++) {
            double s = A[i * k + j];
            for (int p = 0; p < j; p++) s -= A[i * k + p] * A[j * k + p];
            A[i * k + j] = s / d;
        }
        for (int i = 0; i < j; i++) A[i * k + j] = 0.0;
    }
    return 0;
}

static void chol_solve(const double *L, int k, double *b) {
    for (int i = 0; i < k; i++) {
        double s = b[i];
        for (int p = 0; p < i; p++) s -= L[i * k + p] * b[p];
        b[i] = s / L[i * k + i];
    }
    for (int i = k - 1; i >= 0; i--) {
        double s = b[i];
        for (int p = i + 1; p < k; p++) s -= L[p * k + i] * b[p];
        b[i] = s / L[i * k + i];
    }
}

/* Li = L^-1 (both lower triangular). */
static void tri_inv(const double *L, int k, double *Li) {
    memset(Li, 0, sizeof(double) * k * k);
    for (int j = 0; j < k; j++) {
        Li[j * k + j] = 1.0 / L[j * k + j];
        for (int i = j + 1; i < k; i++) {
            double s = 0.0;
            for (int p = j; p < i; p++) s -= L[i * k + p] * Li[p * k + j];
            Li[i * k + j] = s / L[i * k + i];
        }
    }
}

/* C = A B, dense k x k. */
static void matmul(const double *restrict A, const double *restrict B, double *restrict C, int k) {
    for (int i = 0; i < k; i++) {
        double *c = C + i * k;
        for (int j = 0; j < k; j++) c[j] = 0.0;
        for (int p = 0; p < k; p++) {
            double a = A[i * k + p];
            const double *b = B + p * k;
            for (int j = 0; j < k; j++) c[j] += a * b[j];
        }
    }
}

/* W = Li A Li' (Li lower triangular, A symmetric), symmetrised. T: k^2 scratch. */
static void congruence_lower(const double *restrict Li, const double *restrict A, double *restrict W,
                             double *restrict T, int k) {
    for (int i = 0; i < k; i++) { /* T = Li A : row i uses Li[i, 0..i] */
        double *t = T + i * k;
        for (int j = 0; j < k; j++) t[j] = 0.0;
        for (int p = 0; p <= i; p++) {
            double l = Li[i * k + p];
            const double *a = A + p * k;
            for (int j = 0; j < k; j++) t[j] += l * a[j];
        }
    }
    for (int i = 0; i < k; i++) /* W = T Li' : W_ij = sum_{p<=j} T_ip Li_jp */
        for (int j = 0; j <= i; j++) {
            double s = 0.0, s2 = 0.0;
            for (int p = 0; p <= j; p++) s += T[i * k + p] * Li[j * k + p];
            for (int p = 0; p <= i; p++) s2 += T[j * k + p] * Li[i * k + p];
            W[i * k + j] = W[j * k + i] = 0.5 * (s + s2);
        }
}

/* Number of eigenvalues < x of the tridiagonal matrix (d, e) (Sturm sequence). */
static int sturm_count(const double *d, const double *e, int k, double x) {
    double q = d[0] - x;
    int cnt = q < 0.0;
    for (int i = 1; i < k; i++) {
        if (q == 0.0) q = 1e-300;
        q = d[i] - x - e[i - 1] * e[i - 1] / q;
        cnt += q < 0.0;
    }
    return cnt;
}

/* min(λ_min(A), cap) for symmetric A (destroyed): Householder tridiagonalisation, then
 * one Sturm count at cap and, only if λ_min < cap, bisection to a relative 1e-9. */
static double min_eig(double *A, int k, double cap) {
    if (k == 1) return A[0] < cap ? A[0] : cap;
    double d[KMAX], e[KMAX], v[KMAX], p[KMAX];
    for (int i = 0; i < k - 2; i++) {
        int m = k - i - 1; /* length of x = A[i+1:, i] */
        double nrm = 0.0;
        for (int r = 0; r < m; r++) nrm += A[(i + 1 + r) * k + i] * A[(i + 1 + r) * k + i];
        nrm = sqrt(nrm);
        d[i] = A[i * k + i];
        if (nrm == 0.0) { e[i] = 0.0; continue; }
        double x0 = A[(i + 1) * k + i];
        double alpha = x0 >= 0 ? -nrm : nrm;
        e[i] = alpha;
        for (int r = 0; r < m; r++) v[r] = A[(i + 1 + r) * k + i];
        v[0] -= alpha;
        double vv = 0.0;
        for (int r = 0; r < m; r++) vv += v[r] * v[r];
        if (vv == 0.0) continue;
        double beta = 2.0 / vv, K = 0.0;
        for (int r = 0; r < m; r++) {
            double s = 0.0;
            const double *row = A + (i + 1 + r) * k + (i + 1);
            for (int c = 0; c < m; c++) s += row[c] * v[c];
            p[r] = beta * s;
            K += v[r] * p[r];
        }
        K *= 0.5 * beta;
        for (int r = 0; r < m; r++) p[r] -= K * v[r];
        for (int r = 0; r < m; r++) {
            double *row = A + (i + 1 + r) * k + (i + 1);
            for (int c = 0; c < m; c++) row[c] -= v[r] * p[c] + p[r] * v[c];
        }
    }
    d[k - 2] = A[(k - 2) * k + k - 2];
    d[k - 1] = A[(k - 1) * k + k - 1];
    e[k - 2] = A[(k - 1) * k + k - 2];
    double lo = INFINITY, hi = -INFINITY;
    for (int i = 0; i < k; i++) {
        double r = (i > 0 ? fabs(e[i - 1]) : 0.0) + (i < k - 1 ? fabs(e[i]) : 0.0);
        if (d[i] - r < lo) lo = d[i] - r;
        if (d[i] + r > hi) hi = d[i] + r;
    }
    if (cap < hi) {
        if (cap <= lo || sturm_count(d, e, k, cap) == 0) { if (cap <= lo) hi = lo; else return cap; }
        else hi = cap;
    }
    /* relative accuracy 1e-7 on λ_min when it is below a negative cap (a step length), else
     * 1e-12 of the spectral scale (the starting point's shift) */
    if (!isfinite(lo) || !isfinite(hi)) return NAN;
    double scale = fmax(fabs(lo), fabs(hi));
    double tol = hi < 0.0 ? 1e-7 * fabs(hi) : 1e-12 * (scale > 0 ? scale : 1.0);
    for (int guard = 0; guard < 200 && hi - lo > tol; guard++) {
        double mid = 0.5 * (lo + hi);
        if (sturm_count(d, e, k, mid) >= 1) hi = mid; else lo = mid;
    }
    return lo;
}

/* min(t_max, 1/lcap) with t_max the largest t such that X + t dX >= 0 (Li: inverse Cholesky
 * factor of X); lcap > 0: step lengths beyond 1/lcap are never needed. work: 2 k^2. */
static double max_step(const double *Li, const double *dX, int k, double lcap, double *work) {
    congruence_lower(Li, dX, work, work + k * k, k);
    double lam = min_eig(work, k, -lcap);
    if (isnan(lam)) return NAN; /* non-finite data: the caller stops */
    return lam >= -lcap ? 1.0 / lcap : -1.0 / lam;
}

/* sum_q x_q y_q with four accumulators (the single-accumulator loop is latency bound). */
static double dot(const double *restrict x, const double *restrict y, int n) {
    double s0 = 0.0, s1 = 0.0, s2 = 0.0, s3 = 0.0;
    int q = 0;
    for (; q + 3 < n; q += 4) {
        s0 += x[q] * y[q]; s1 += x[q + 1] * y[q + 1]; s2 += x[q + 2] * y[q + 2]; s3 += x[q + 3] * y[q + 3];
    }
    for (; q < n; q++) s0 += x[q] * y[q];
    return (s0 + s1) + (s2 + s3);
}

typedef struct { int nb, N, nu, kk; int k[BMAX], off[BMAX], offF[BMAX]; } layout;

/*
 * nb blocks of sizes k[b]; N variables; F0: concatenated k_b^2 constants; F: for each
 * block the N matrices (k_b^2 each), block after block; nz[b*N + j] != 0 iff F_bj != 0.
 * z: start (if use_start) and result. Returns info->status.
 */
int ipm_solve(int nb, const int *k, int N, const double *F0, const double *F, const unsigned char *nz,
              const double *c, double *z, const ipm_settings *st, ipm_info *info) {
    double t_start = now_s();
    layout Lo;
    info->status = 3; info->iterations = 0; info->feasible_since = -1; info->best_feasible_obj = INFINITY;
    info->elapsed = 0.0;
    if (nb > BMAX || nb < 1 || N < 1) return 3;
    Lo.nb = nb; Lo.N = N; Lo.nu = 0; Lo.kk = 0;
    int kmax = 1;
    for (int b = 0, of = 0; b < nb; b++) {
        if (k[b] > KMAX || k[b] < 1) return 3;
        Lo.k[b] = k[b]; Lo.off[b] = Lo.kk; Lo.offF[b] = of;
        Lo.kk += k[b] * k[b]; of += N * k[b] * k[b]; Lo.nu += k[b];
        if (k[b] > kmax) kmax = k[b];
    }
    int kk = Lo.kk, km2 = kmax * kmax;
    size_t sz = (size_t)12 * kk + (size_t)6 * km2 + (size_t)N * km2 + (size_t)2 * N * N + (size_t)4 * N;
    double *mem = (double *)calloc(sz, sizeof(double));
    if (!mem) return 3;
    /* the nonzeros of every F_bj: entries sp_idx/sp_val[sp_start[b*N+j] .. sp_start[b*N+j+1]) */
    int nnz_total = 0;
    for (int b = 0; b < nb; b++)
        for (int j = 0; j < N; j++) if (nz[b * N + j]) {
            const double *Fj = F + Lo.offF[b] + (size_t)j * k[b] * k[b];
            for (int i = 0; i < k[b] * k[b]; i++) nnz_total += Fj[i] != 0.0;
        }
    int *sp_start = (int *)malloc(sizeof(int) * (nb * N + 1) + sizeof(int) * (nnz_total + 1));
    double *sp_val = (double *)malloc(sizeof(double) * (nnz_total + 1));
    if (!sp_start || !sp_val) { free(mem); free(sp_start); free(sp_val); return 3; }

    int *sp_idx = sp_start + nb * N + 1;
    {
        int q = 0;
        for (int b = 0; b < nb; b++)
            for (int j = 0; j < N; j++) {
                sp_start[b * N + j] = q;
                if (!nz[b * N + j]) continue;
                const double *Fj = F + Lo.offF[b] + (size_t)j * k[b] * k[b];
                for (int i = 0; i < k[b] * k[b]; i++) if (Fj[i] != 0.0) { sp_idx[q] = i; sp_val[q] = Fj[i]; q++; }
            }
        sp_start[nb * N] = q;
    }
#define SP_BEGIN(b, j) (sp_start[(b) * N + (j)])
#define SP_END(b, j) (sp_start[(b) * N + (j) + 1])
    double *S = mem, *Z = S + kk, *Si = Z + kk, *LiS = Si + kk, *RZ = LiS + kk, *LiZ = RZ + kk;
    double *rP = LiZ + kk, *dS = rP + kk, *dZ = dS + kk, *dSa = dZ + kk, *dZa = dSa + kk, *Cr = dZa + kk;
    double *W1 = Cr + kk, *W2 = W1 + km2, *W3 = W2 + km2, *W4 = W3 + 2 * km2; /* W3: 2 km2 */
    double *G = W4 + 2 * km2, *M = G + (size_t)N * km2, *LM = M + N * N, *rhs = LM + N * N, *dz = rhs + N;
    double *AZ = dz + N;
    double f0max = 0.0, cmax = 0.0;
    for (int i = 0; i < kk; i++) if (fabs(F0[i]) > f0max) f0max = fabs(F0[i]);
    for (int j = 0; j < N; j++) if (fabs(c[j]) > cmax) cmax = fabs(c[j]);
    if (!st->use_start) for (int j = 0; j < N; j++) z[j] = 0.0;
#define FB(b, j) (F + Lo.offF[b] + (size_t)(j) * k[b] * k[b])
#define NZ(b, j) (nz[(b) * N + (j)])
    /* starting point */
    for (int b = 0; b < nb; b++) {
        int kb = k[b], n2 = kb * kb;
        double *Sb = S + Lo.off[b], *Zb = Z + Lo.off[b];
        memset(Sb, 0, sizeof(double) * n2);
        memset(Zb, 0, sizeof(double) * n2);
        if (st->use_start) {
            memcpy(Sb, F0 + Lo.off[b], sizeof(double) * n2);
            for (int j = 0; j < N; j++) if (NZ(b, j) && z[j] != 0.0) {
                const double *Fj = FB(b, j);
                for (int i = 0; i < n2; i++) Sb[i] += z[j] * Fj[i];
            }
            memcpy(W1, Sb, sizeof(double) * n2);
            double lmin = min_eig(W1, kb, INFINITY);
            double shift = lmin > 1e-3 * st->init_scale ? 0.0 : st->init_scale - lmin;
            for (int i = 0; i < kb; i++) Sb[i * kb + i] += shift;
        } else {
            for (int i = 0; i < kb; i++) Sb[i * kb + i] = st->init_scale;
        }
        for (int i = 0; i < kb; i++) Zb[i * kb + i] = st->init_scale;
    }
    info->status = 1;
    int it, feasible = 0;
    double t_last = t_start, t_iter = st->iter_time > 0.0 ? st->iter_time : 0.0;
    for (it = 0; it <= st->max_iter; it++) {
        /* residuals and measures */
        double pinf = 0.0, mu = 0.0, dobj = 0.0, pobj = 0.0, dinf = 0.0;
        for (int j = 0; j < N; j++) { AZ[j] = 0.0; pobj += c[j] * z[j]; }
        for (int b = 0; b < nb; b++) {
            int n2 = k[b] * k[b];
            double *r = rP + Lo.off[b];
            const double *Sb = S + Lo.off[b], *Zb = Z + Lo.off[b], *F0b = F0 + Lo.off[b];
            memcpy(r, F0b, sizeof(double) * n2);
            for (int j = 0; j < N; j++) {
                double s = 0.0, zj = z[j];
                for (int q = SP_BEGIN(b, j); q < SP_END(b, j); q++) {
                    r[sp_idx[q]] += zj * sp_val[q];
                    s += sp_val[q] * Zb[sp_idx[q]];
                }
                AZ[j] += s;
            }
            for (int i = 0; i < n2; i++) {
                r[i] -= Sb[i];
                if (fabs(r[i]) > pinf) pinf = fabs(r[i]);
                mu += Sb[i] * Zb[i];
                dobj -= F0b[i] * Zb[i];
            }
        }
        for (int j = 0; j < N; j++) { double d = fabs(c[j] - AZ[j]); if (d > dinf) dinf = d; }
        mu /= Lo.nu; pinf /= 1.0 + f0max; dinf /= 1.0 + cmax;
        double gap = fabs(pobj - dobj) / (1.0 + fabs(pobj));
        info->pobj = pobj; info->dobj = dobj; info->gap = gap; info->pinf = pinf; info->dinf = dinf;
        info->mu = mu; info->iterations = it;
        feasible = pinf <= st->tol_pfeas;
        if (feasible) {
            if (info->feasible_since < 0) info->feasible_since = it;
            info->best_feasible_obj = pobj;
        } else {
            info->best_feasible_obj = INFINITY;
        }
        if (!isfinite(mu) || !isfinite(pobj) || !isfinite(gap)) { info->status = 3; break; }
        if (gap <= st->tol_gap && feasible && dinf <= st->tol_dfeas) { info->status = 0; break; }
        if (mu > 1e12 * (1.0 + st->init_scale) || fabs(pobj) > 1e12 * (1.0 + fabs(info->dobj) + f0max)) {
            info->status = 4; /* diverging: (33) is probably infeasible at this state */
            break;
        }
        if (it == st->max_iter) { info->status = 1; break; }
        if (st->time_limit > 0.0) { /* stop if the next iteration would end past the limit */
            double t_now = now_s();
            if (it > 0 && t_now - t_last > t_iter) t_iter = t_now - t_last; /* the longest so far */
            t_last = t_now;
            if (t_now - t_start + t_iter > st->time_limit) { info->status = 2; break; }
        }

        /* factorizations: S = Ls Ls', LiS = Ls^-1, Si = LiS' LiS; Z = RZ RZ', LiZ = RZ^-1 */
        int fail = 0;
        for (int b = 0; b < nb && !fail; b++) {
            int kb = k[b], n2 = kb * kb, o = Lo.off[b];
            memcpy(W1, S + o, sizeof(double) * n2);
            if (chol(W1, kb)) { fail = 1; break; }
            tri_inv(W1, kb, LiS + o);
            const double *Li = LiS + o;
            double *Sib = Si + o;
            for (int i = 0; i < kb; i++)
                for (int j = 0; j <= i; j++) {
                    double s = 0.0;
                    for (int p = i; p < kb; p++) s += Li[p * kb + i] * Li[p * kb + j];
                    Sib[i * kb + j] = Sib[j * kb + i] = s;
                }
            memcpy(RZ + o, Z + o, sizeof(double) * n2);
            if (chol(RZ + o, kb)) { fail = 1; break; }
            tri_inv(RZ + o, kb, LiZ + o);
        }
        if (fail) { info->status = 3; break; }
        /* Schur complement as a Gram matrix: G_j = RZ' F_j LiS' */
        memset(M, 0, sizeof(double) * N * N);
        for (int b = 0; b < nb; b++) {
            int kb = k[b], n2 = kb * kb, o = Lo.off[b];
            const double *R = RZ + o, *Li = LiS + o;
            for (int j = 0; j < N; j++) {
                double *Gj = G + (size_t)j * km2;
                if (!NZ(b, j)) continue;
                /* W1 = F_j Li' : W1[a, c] = sum_p F_j[a, p] Li[c, p], p <= c (nonzeros of F_j only) */
                memset(W1, 0, sizeof(double) * n2);
                for (int q = SP_BEGIN(b, j); q < SP_END(b, j); q++) {
                    int a = sp_idx[q] / kb, p = sp_idx[q] % kb;
                    double f = sp_val[q];
                    double *restrict w = W1 + a * kb;
                    for (int cc = p; cc < kb; cc++) w[cc] += f * Li[cc * kb + p];
                }
                /* Gj = R' W1 : Gj[a, cc] = sum_{p >= a} R[p, a] W1[p, cc] */
                for (int a = 0; a < kb; a++) {
                    double *restrict g = Gj + a * kb;
                    for (int cc = 0; cc < kb; cc++) g[cc] = 0.0;
                    for (int p = a; p < kb; p++) {
                        double r = R[p * kb + a];
                        const double *restrict w = W1 + p * kb;
                        for (int cc = 0; cc < kb; cc++) g[cc] += r * w[cc];
                    }
                }
            }
            for (int j = 0; j < N; j++) if (NZ(b, j))
                for (int i = 0; i <= j; i++) if (NZ(b, i)) {
                    const double *gi = G + (size_t)i * km2, *gj = G + (size_t)j * km2;
                    M[i * N + j] += dot(gi, gj, n2);
                }
        }
        for (int i = 0; i < N; i++) for (int j = 0; j < i; j++) M[i * N + j] = M[j * N + i];
        memcpy(LM, M, sizeof(double) * N * N);
        if (chol(LM, N)) { /* regularise once, relative to the diagonal */
            double dmax = 0.0;
            for (int i = 0; i < N; i++) if (M[i * N + i] > dmax) dmax = M[i * N + i];
            memcpy(LM, M, sizeof(double) * N * N);
            for (int i = 0; i < N; i++) LM[i * N + i] += 1e-14 * dmax;
            if (chol(LM, N)) { info->status = 3; break; }
        }
        int rp_zero = pinf == 0.0;
        double alp = 0.0, ald = 0.0, sig = 0.0;
        for (int pass = 0; pass < 2; pass++) {
            for (int j = 0; j < N; j++) rhs[j] = -c[j];
            for (int b = 0; b < nb; b++) {
                int kb = k[b], n2 = kb * kb, o = Lo.off[b];
                const double *Sib = Si + o;
                double *Q = W2;
                for (int i = 0; i < n2; i++) Q[i] = sig * mu * Sib[i];
                if (!rp_zero) {
                    matmul(Z + o, rP + o, W1, kb);
                    matmul(W1, Sib, W3, kb);
                    for (int i = 0; i < n2; i++) Q[i] -= W3[i];
                }
                if (pass == 1) { /* corrector C_b = dZa dSa S^-1, kept for dZ */
                    matmul(dZa + o, dSa + o, W1, kb);
                    matmul(W1, Sib, Cr + o, kb);
                    for (int i = 0; i < n2; i++) Q[i] -= Cr[o + i];
                }
                for (int i = 0; i < kb; i++) /* tr(F Q) = tr(F sym(Q)) for symmetric F */
                    for (int j = 0; j < i; j++) Q[i * kb + j] = Q[j * kb + i] = 0.5 * (Q[i * kb + j] + Q[j * kb + i]);
                for (int j = 0; j < N; j++) {
                    double acc = 0.0;
                    for (int q = SP_BEGIN(b, j); q < SP_END(b, j); q++) acc += sp_val[q] * Q[sp_idx[q]];
                    rhs[j] += acc;
                }
            }
            memcpy(dz, rhs, sizeof(double) * N);
            chol_solve(LM, N, dz);
            double tp = INFINITY, td = INFINITY;
            for (int b = 0; b < nb; b++) {
                int kb = k[b], n2 = kb * kb, o = Lo.off[b];
                double *dSb = (pass == 0 ? dSa : dS) + o, *dZb = (pass == 0 ? dZa : dZ) + o;
                const double *Sib = Si + o, *Zb = Z + o;
                memcpy(dSb, rP + o, sizeof(double) * n2);
                for (int j = 0; j < N; j++) {
                    double dj = dz[j];
                    for (int q = SP_BEGIN(b, j); q < SP_END(b, j); q++) dSb[sp_idx[q]] += dj * sp_val[q];
                }
                matmul(Zb, dSb, W1, kb);
                matmul(W1, Sib, W2, kb);
                for (int i = 0; i < n2; i++) W2[i] = sig * mu * Sib[i] - Zb[i] - W2[i];
                if (pass == 1) for (int i = 0; i < n2; i++) W2[i] -= Cr[o + i];
                for (int i = 0; i < kb; i++)
                    for (int j = 0; j <= i; j++) dZb[i * kb + j] = dZb[j * kb + i] = 0.5 * (W2[i * kb + j] + W2[j * kb + i]);
                double lcap = pass == 0 ? 1.0 : st->step_frac; /* steps are capped at 1 */
                double t = max_step(LiS + o, dSb, kb, lcap, W3);
                if (t < tp) tp = t;
                t = max_step(LiZ + o, dZb, kb, lcap, W3);
                if (t < td) td = t;
                if (isnan(tp) || isnan(td) || isnan(t)) fail = 1;
            }
            if (fail) break;
            if (pass == 0) {
                double ap = tp < 1.0 ? tp : 1.0, ad = td < 1.0 ? td : 1.0, mua = 0.0;
                for (int i = 0; i < kk; i++) mua += (S[i] + ap * dSa[i]) * (Z[i] + ad * dZa[i]);
                mua /= Lo.nu;
                double ratio = mua / mu;
                if (ratio < 0.0) ratio = 0.0;
                if (ratio > 1.0) ratio = 1.0;
                sig = ratio * ratio * ratio;
            } else {
                alp = st->step_frac * tp; if (alp > 1.0) alp = 1.0;
                ald = st->step_frac * td; if (ald > 1.0) ald = 1.0;
            }
        }
        if (fail) { info->status = 3; break; }
        for (int j = 0; j < N; j++) z[j] += alp * dz[j];
        for (int i = 0; i < kk; i++) { S[i] += alp * dS[i]; Z[i] += ald * dZ[i]; }
        if (alp == 1.0) { /* full primal step: S = F(z) exactly, r_P = 0 from now on */
            for (int b = 0; b < nb; b++) {
                int n2 = k[b] * k[b], o = Lo.off[b];
                memcpy(S + o, F0 + o, sizeof(double) * n2);
                for (int j = 0; j < N; j++) {
                    double zj = z[j];
                    for (int q = SP_BEGIN(b, j); q < SP_END(b, j); q++) S[o + sp_idx[q]] += zj * sp_val[q];
                }
            }
        }
    }
#undef FB
#undef NZ
#undef SP_BEGIN
#undef SP_END
    free(mem);
    free(sp_start);
    free(sp_val);
    info->elapsed = now_s() - t_start;
    return info->status;
}
