/*
 * block_solver.c -- the bordered block-triangular direct linear solver (see block_solver.h).
 *
 * A custom SUNLinearSolver (ls_ops.h): an empty one with our operations in its table.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "block_solver.h"
#include "ls_ops.h"

/* the band sweeps are short axpy loops: vectorised (element-wise, so the same values as -O2) */
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC optimize("O3")
#endif

typedef struct {
  const cosim_blockplan *bp;
  int m;                   /* border size */
  double *band;            /* the diagonal blocks' band storage (LU in place) */
  double **col;            /* n_int column pointers into band */
  sunindextype *piv;       /* n_int pivots, block-local */
  double *inv;             /* n_int reciprocal pivots */
  int *utop;               /* n_int: first row of U's column that is not zero (block-local) */
  double *low, *fv;        /* values of the strictly lower interior entries and of F */
  double *X;               /* n_ecols columns of K^-1 E (n_int each) */
  double *S, **Scol;       /* m x m Schur complement, column-major, LU in place */
  sunindextype *Spiv;
  double *w;               /* n work */
  int *src;                /* per block: the block whose factors it uses (itself, or its twin) */
  sunindextype last_flag;
} block_content;

#define CONTENT(S) ((block_content *)cosim_ls_content(S))

/* Solve with one factored block (SUNDlsMat_bandGBTRF's storage: multipliers below the diagonal,
   negated; U above), like SUNDlsMat_bandGBTRS but multiplying by reciprocal pivots and skipping
   the zero top of U's columns (no pivoting happened there): the lattice's solves are latency
   bound, and most of U's stored upper band is zero. */
static void band_solve(double **a, int n, int smu, int ml, const sunindextype *p, const double *inv,
                       const int *utop, double *b) {
  int k, i;
  for (k = 0; k < n - 1; k++) {
    const double *d = a[k] + smu;
    int l = p[k], last = k + ml < n - 1 ? k + ml : n - 1;
    double mult = b[l];
    if (l != k) { b[l] = b[k]; b[k] = mult; }
    if (mult != 0.0)
      for (i = k + 1; i <= last; i++) b[i] += mult * d[i - k];
  }
  for (k = n - 1; k >= 0; k--) {
    const double *d = a[k] + smu;
    double mult;
    b[k] *= inv[k];
    mult = -b[k];
    if (mult != 0.0)
      for (i = utop[k]; i < k; i++) b[i] += mult * d[i - k];
  }
}

/* x (n_int, right-hand side in the permuted row order) := K^-1 x (permuted column order) */
static void interior_solve(block_content *c, double *x) {
  const cosim_blockplan *bp = c->bp;
  int k, r, e;
  for (k = 0; k < bp->n_blocks; k++) {
    int s = bp->block_start[k], nk = bp->block_start[k + 1] - s;
    for (r = s; r < s + nk; r++) {
      double acc = x[r];
      for (e = bp->low_ptr[r]; e < bp->low_ptr[r + 1]; e++) acc -= c->low[e] * x[bp->low_col[e]];
      x[r] = acc;
    }
    if (nk == 1) {
      x[s] *= c->inv[s];
    } else if (c->src[k] != k) {   /* D_k = diag(sr) D_t diag(sc): x = D_t^-1 (x / sr) / sc */
      int t = c->src[k], st = bp->block_start[t];
      for (r = s; r < s + nk; r++) x[r] /= bp->twin_sr[r];
      band_solve(c->col + st, nk, bp->block_mu[t] + bp->block_ml[t], bp->block_ml[t], c->piv + st,
                 c->inv + st, c->utop + st, x + s);
      for (r = s; r < s + nk; r++) x[r] /= bp->twin_sc[r];
    } else {
      band_solve(c->col + s, nk, bp->block_mu[k] + bp->block_ml[k], bp->block_ml[k], c->piv + s,
                 c->inv + s, c->utop + s, x + s);
    }
  }
}

/* k's twin if block k's values are its twin's, scaled, to round-off; else k */
static int twin_of(const block_content *c, int k) {
  const cosim_blockplan *bp = c->bp;
  const double *a = c->band;
  double big = 0.0, err = 0.0;
  int e;
  if (bp->block_twin[k] < 0) return k;
  for (e = bp->twin_ptr[k]; e < bp->twin_ptr[k + 1]; e++) {
    double v = a[bp->twin_off[e]], d = fabs(v - bp->twin_scale[e] * a[bp->twin_ref[e]]);
    if (d > err) err = d;
    if (fabs(v) > big) big = fabs(v);
  }
  return err <= 1e-12 * big ? bp->block_twin[k] : k;
}

static int ls_gettype(SUNLinearSolver S) { (void)S; return SUNLINEARSOLVER_DIRECT; }
static SUNErrCode ls_initialize(SUNLinearSolver S) { CONTENT(S)->last_flag = 0; return 0; }
static sunindextype ls_lastflag(SUNLinearSolver S) { return CONTENT(S)->last_flag; }

static SUNErrCode ls_space(SUNLinearSolver S, long int *lrw, long int *liw) {
  block_content *c = CONTENT(S);
  const cosim_blockplan *bp = c->bp;
  *lrw = (long)bp->band_size + bp->n_low + bp->n_f + (long)bp->n_ecols * bp->n_int + (long)c->m * c->m + bp->n;
  *liw = (long)bp->n_int + c->m;
  return 0;
}

static int ls_setup(SUNLinearSolver S, SUNMatrix A) {
  block_content *c = CONTENT(S);
  const cosim_blockplan *bp = c->bp;
  const double *v = SUNSparseMatrix_Data(A);
  int k, e, j, i, ni = bp->n_int, m = c->m;
  sunindextype ier;
  memset(c->band, 0, sizeof(double) * (size_t)bp->band_size);
  for (e = 0; e < bp->n_diag; e++) c->band[bp->diag_off[e]] = v[bp->diag_q[e]];
  for (k = 0; k < bp->n_blocks; k++) c->src[k] = twin_of(c, k);   /* before any block is factored */
  for (k = 0; k < bp->n_blocks; k++) {
    int s = bp->block_start[k], nk = bp->block_start[k + 1] - s;
    if (c->src[k] != k) continue;
    int smu = bp->block_mu[k] + bp->block_ml[k], j, i;
    if (nk == 1) {
      ier = c->col[s][smu] == 0.0 ? 1 : 0;
    } else {
      ier = SUNDlsMat_bandGBTRF(c->col + s, nk, bp->block_mu[k], bp->block_ml[k], smu, c->piv + s);
    }
    if (ier > 0) { c->last_flag = s + ier; return SUNLS_LUFACT_FAIL; }
    for (j = 0; j < nk; j++) {
      const double *d = c->col[s + j] + smu;
      c->inv[s + j] = 1.0 / d[0];
      for (i = j - smu > 0 ? j - smu : 0; i < j && d[i - j] == 0.0; i++) {}
      c->utop[s + j] = i;
    }
  }
  for (e = 0; e < bp->n_low; e++) c->low[e] = v[bp->low_q[e]];
  for (e = 0; e < bp->n_f; e++) c->fv[e] = v[bp->f_q[e]];
  /* X = K^-1 E, one column per border column the interior depends on */
  memset(c->X, 0, sizeof(double) * (size_t)bp->n_ecols * (size_t)ni);
  for (e = 0; e < bp->n_e; e++) {
    for (j = 0; j < bp->n_ecols && bp->e_cols[j] != bp->e_col[e]; j++) {}
    c->X[(size_t)j * ni + bp->e_row[e]] += v[bp->e_q[e]];
  }
  for (j = 0; j < bp->n_ecols; j++) interior_solve(c, c->X + (size_t)j * ni);
  /* S = G - F X */
  memset(c->S, 0, sizeof(double) * (size_t)m * (size_t)m);
  for (e = 0; e < bp->n_g; e++) c->Scol[bp->g_col[e]][bp->g_row[e]] += v[bp->g_q[e]];
  for (i = 0; i < m; i++)
    for (j = 0; j < bp->n_ecols; j++) {
      const double *x = c->X + (size_t)j * ni;
      double acc = 0.0;
      for (e = bp->f_ptr[i]; e < bp->f_ptr[i + 1]; e++) acc += c->fv[e] * x[bp->f_col[e]];
      c->Scol[bp->e_cols[j]][i] -= acc;
    }
  ier = SUNDlsMat_denseGETRF(c->Scol, m, m, c->Spiv);
  if (ier > 0) { c->last_flag = ni + ier; return SUNLS_LUFACT_FAIL; }
  c->last_flag = 0;
  return 0;
}

static int ls_solve(SUNLinearSolver S, SUNMatrix A, N_Vector x, N_Vector b, sunrealtype tol) {
  block_content *c = CONTENT(S);
  const cosim_blockplan *bp = c->bp;
  const double *bb = N_VGetArrayPointer(b);
  double *xx = N_VGetArrayPointer(x), *w = c->w, *wb = c->w + bp->n_int;
  int r, i, e, j, ni = bp->n_int;
  (void)A; (void)tol;
  for (r = 0; r < bp->n; r++) w[r] = bb[bp->row_perm[r]];
  interior_solve(c, w);
  for (i = 0; i < c->m; i++) {
    double acc = wb[i];
    for (e = bp->f_ptr[i]; e < bp->f_ptr[i + 1]; e++) acc -= c->fv[e] * w[bp->f_col[e]];
    wb[i] = acc;
  }
  SUNDlsMat_denseGETRS(c->Scol, c->m, c->Spiv, wb);
  for (j = 0; j < bp->n_ecols; j++) {
    const double *X = c->X + (size_t)j * ni;
    double xb = wb[bp->e_cols[j]];
    if (xb == 0.0) continue;
    for (r = 0; r < ni; r++) w[r] -= X[r] * xb;
  }
  for (r = 0; r < bp->n; r++) xx[bp->col_perm[r]] = w[r];
  c->last_flag = 0;
  return 0;
}

static void content_free(block_content *c) {
  if (!c) return;
  free(c->band); free(c->col); free(c->piv); free(c->inv); free(c->utop); free(c->low); free(c->fv); free(c->X);
  free(c->S); free(c->Scol); free(c->Spiv); free(c->w); free(c->src);
  free(c);
}

static void release(void *c) { content_free((block_content *)c); }
static SUNErrCode ls_free(SUNLinearSolver S) { return cosim_ls_free(S, release); }

SUNLinearSolver cosim_block_solver(const cosim_blockplan *bp, SUNContext sunctx) {
  static const cosim_ls_ops ops = {ls_gettype, ls_initialize, ls_setup, ls_solve, ls_lastflag, ls_space, ls_free};
  SUNLinearSolver S;
  block_content *c;
  int k, j, m = bp->n - bp->n_int, ni = bp->n_int;
  if (m < 1 || ni < 1) return NULL;
  c = (block_content *)calloc(1, sizeof(*c));
  if (!c) return NULL;
  c->bp = bp;
  c->m = m;
  c->band = (double *)calloc((size_t)bp->band_size + 1, sizeof(double));
  c->col = (double **)calloc((size_t)ni, sizeof(double *));
  c->piv = (sunindextype *)calloc((size_t)ni, sizeof(sunindextype));
  c->inv = (double *)calloc((size_t)ni, sizeof(double));
  c->utop = (int *)calloc((size_t)ni, sizeof(int));
  c->low = (double *)calloc((size_t)bp->n_low + 1, sizeof(double));
  c->fv = (double *)calloc((size_t)bp->n_f + 1, sizeof(double));
  c->X = (double *)calloc((size_t)bp->n_ecols * (size_t)ni + 1, sizeof(double));
  c->S = (double *)calloc((size_t)m * (size_t)m, sizeof(double));
  c->Scol = (double **)calloc((size_t)m, sizeof(double *));
  c->Spiv = (sunindextype *)calloc((size_t)m, sizeof(sunindextype));
  c->w = (double *)calloc((size_t)bp->n, sizeof(double));
  c->src = (int *)calloc((size_t)bp->n_blocks, sizeof(int));
  if (!c->band || !c->col || !c->piv || !c->inv || !c->utop || !c->low || !c->fv || !c->X || !c->S || !c->Scol || !c->Spiv || !c->w || !c->src) {
    content_free(c);
    return NULL;
  }
  for (k = 0; k < bp->n_blocks; k++) {
    int s = bp->block_start[k], ld = 2 * bp->block_ml[k] + bp->block_mu[k] + 1;
    for (j = s; j < bp->block_start[k + 1]; j++) c->col[j] = c->band + bp->block_off[k] + (size_t)(j - s) * ld;
  }
  for (j = 0; j < m; j++) c->Scol[j] = c->S + (size_t)j * m;
  S = cosim_ls_make(sunctx, c, &ops);
  if (!S) content_free(c);
  return S;
}

/* One setup and one solve outside IDA (tests and diagnostics): x = A^-1 b for the matrix with the
   pattern values `values` (nnz, CSC order). Returns 0, SUNLS_LUFACT_FAIL (singular), or -1. */
int cosim_block_check(const cosim_blockplan *bp, int nnz, const double *values, const double *b,
                      double *x) {
  SUNContext ctx = NULL;
  SUNMatrix A = NULL;
  SUNLinearSolver S = NULL;
  N_Vector vb = NULL, vx = NULL;
  int flag = -1;
  if (SUNContext_Create(SUN_COMM_NULL, &ctx) != 0 || !ctx) return -1;
  A = SUNSparseMatrix(bp->n, bp->n, nnz > 0 ? nnz : 1, CSC_MAT, ctx);
  vb = N_VNew_Serial(bp->n, ctx);
  vx = N_VNew_Serial(bp->n, ctx);
  S = (A && vb && vx) ? cosim_block_solver(bp, ctx) : NULL;
  if (S) {
    memcpy(SUNSparseMatrix_Data(A), values, sizeof(double) * (size_t)nnz);
    memcpy(N_VGetArrayPointer(vb), b, sizeof(double) * (size_t)bp->n);
    flag = ls_setup(S, A);
    if (flag == 0) flag = ls_solve(S, A, vx, vb, 0.0);
    if (flag == 0) memcpy(x, N_VGetArrayPointer(vx), sizeof(double) * (size_t)bp->n);
    ls_free(S);
  }
  if (vx) N_VDestroy(vx);
  if (vb) N_VDestroy(vb);
  if (A) SUNMatDestroy(A);
  SUNContext_Free(&ctx);
  return flag;
}
