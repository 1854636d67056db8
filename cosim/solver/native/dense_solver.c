/*
 * dense_solver.c -- SUNDIALS' dense LU with solves over the factors' nonzeros, and the FMU runtime's LU
 * (see dense_solver.h).
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "dense_solver.h"
#include "ls_ops.h"

typedef struct {
  int n;
  sunindextype *piv;       /* n pivots (SUNDlsMat_denseGETRF's) */
  int *lptr, *lrow;        /* column k of L below the diagonal: rows lrow[lptr[k] .. lptr[k + 1]) */
  int *uptr, *urow;        /* column k of U above the diagonal */
  double *lval, *uval, *diag;
  double **cols;           /* n column pointers of a scratch matrix (cosim_dense_check) */
  sunindextype last_flag;
} dense_content;

#define DENSE(S) ((dense_content *)cosim_ls_content(S))

static void dense_content_free(dense_content *c) {
  if (!c) return;
  free(c->piv); free(c->lptr); free(c->lrow); free(c->uptr); free(c->urow);
  free(c->lval); free(c->uval); free(c->diag); free(c->cols);
  free(c);
}

static dense_content *dense_content_new(int n) {
  dense_content *c = (dense_content *)calloc(1, sizeof(*c));
  size_t half = (size_t)n * (size_t)(n > 1 ? n - 1 : 1) / 2 + 1;
  if (!c) return NULL;
  c->n = n;
  c->piv = (sunindextype *)calloc((size_t)n, sizeof(sunindextype));
  c->lptr = (int *)calloc((size_t)n + 1, sizeof(int));
  c->uptr = (int *)calloc((size_t)n + 1, sizeof(int));
  c->lrow = (int *)calloc(half, sizeof(int));
  c->urow = (int *)calloc(half, sizeof(int));
  c->lval = (double *)calloc(half, sizeof(double));
  c->uval = (double *)calloc(half, sizeof(double));
  c->diag = (double *)calloc((size_t)n, sizeof(double));
  c->cols = (double **)calloc((size_t)n, sizeof(double *));
  if (!c->piv || !c->lptr || !c->uptr || !c->lrow || !c->urow || !c->lval || !c->uval || !c->diag || !c->cols) {
    dense_content_free(c);
    return NULL;
  }
  return c;
}

/* factor the columns in place and list the factors' nonzeros */
static int dense_factor(dense_content *c, double **a) {
  int n = c->n, k, i, nl = 0, nu = 0;
  sunindextype ier = SUNDlsMat_denseGETRF(a, n, n, c->piv);
  if (ier > 0) { c->last_flag = ier; return SUNLS_LUFACT_FAIL; }
  for (k = 0; k < n; k++) {
    const double *col = a[k];
    c->lptr[k] = nl;
    for (i = k + 1; i < n; i++)
      if (col[i] != 0.0) { c->lrow[nl] = i; c->lval[nl++] = col[i]; }
    c->uptr[k] = nu;
    for (i = 0; i < k; i++)
      if (col[i] != 0.0) { c->urow[nu] = i; c->uval[nu++] = col[i]; }
    c->diag[k] = col[k];
  }
  c->lptr[n] = nl;
  c->uptr[n] = nu;
  c->last_flag = 0;
  return 0;
}

/* SUNDlsMat_denseGETRS's loops, over the listed entries */
static void dense_solve_in_place(const dense_content *c, double *b) {
  int n = c->n, k, e;
  for (k = 0; k < n; k++) {
    sunindextype pk = c->piv[k];
    if (pk != k) { double t = b[k]; b[k] = b[pk]; b[pk] = t; }
  }
  for (k = 0; k < n - 1; k++) {
    double bk = b[k];
    for (e = c->lptr[k]; e < c->lptr[k + 1]; e++) b[c->lrow[e]] -= c->lval[e] * bk;
  }
  for (k = n - 1; k > 0; k--) {
    double t;
    b[k] /= c->diag[k];
    t = -b[k];
    for (e = c->uptr[k]; e < c->uptr[k + 1]; e++) b[c->urow[e]] += t * c->uval[e];
  }
  b[0] /= c->diag[0];
}

static int dense_gettype(SUNLinearSolver S) { (void)S; return SUNLINEARSOLVER_DIRECT; }
static SUNErrCode dense_initialize(SUNLinearSolver S) { DENSE(S)->last_flag = 0; return 0; }
static sunindextype dense_lastflag(SUNLinearSolver S) { return DENSE(S)->last_flag; }

static SUNErrCode dense_space(SUNLinearSolver S, long int *lrw, long int *liw) {
  long n = DENSE(S)->n;
  *lrw = n * (n - 1) + n;
  *liw = n * (n - 1) + 3 * n + 2;
  return 0;
}

static int dense_setup(SUNLinearSolver S, SUNMatrix A) { return dense_factor(DENSE(S), SUNDenseMatrix_Cols(A)); }

static int dense_solve(SUNLinearSolver S, SUNMatrix A, N_Vector x, N_Vector b, sunrealtype tol) {
  dense_content *c = DENSE(S);
  (void)A; (void)tol;
  memcpy(N_VGetArrayPointer(x), N_VGetArrayPointer(b), sizeof(double) * (size_t)c->n);
  dense_solve_in_place(c, N_VGetArrayPointer(x));
  c->last_flag = 0;
  return 0;
}

static void dense_release(void *c) { dense_content_free((dense_content *)c); }
static SUNErrCode dense_free(SUNLinearSolver S) { return cosim_ls_free(S, dense_release); }

SUNLinearSolver cosim_dense_solver(int n, SUNContext sunctx) {
  static const cosim_ls_ops ops = {dense_gettype, dense_initialize, dense_setup, dense_solve, dense_lastflag, dense_space, dense_free};
  dense_content *c;
  SUNLinearSolver S;
  if (n < 1) return NULL;
  c = dense_content_new(n);
  if (!c) return NULL;
  S = cosim_ls_make(sunctx, c, &ops);
  if (!S) dense_content_free(c);
  return S;
}

int cosim_dense_check(int n, const double *a, const double *b, double *x, double *x_ref) {
  dense_content *c = n > 0 ? dense_content_new(n) : NULL;
  double *lu = c ? (double *)malloc(sizeof(double) * (size_t)n * (size_t)n) : NULL;
  int k, flag = -1;
  if (lu) {
    memcpy(lu, a, sizeof(double) * (size_t)n * (size_t)n);
    for (k = 0; k < n; k++) c->cols[k] = lu + (size_t)k * n;
    flag = dense_factor(c, c->cols);
    if (flag == 0) {
      memcpy(x, b, sizeof(double) * (size_t)n);
      dense_solve_in_place(c, x);
      memcpy(x_ref, b, sizeof(double) * (size_t)n);
      SUNDlsMat_denseGETRS(c->cols, n, c->piv, x_ref);
    }
  }
  free(lu);
  dense_content_free(c);
  return flag;
}

static void swap_rows(double *A, int n, int k, int p) {
  int j;
  for (j = 0; j < n; j++) {
    double tmp = A[k + (size_t)n * j];
    A[k + (size_t)n * j] = A[p + (size_t)n * j];
    A[p + (size_t)n * j] = tmp;
  }
}

int cosim_lu_factor(double *A, int n, int *piv) {
  int i, j, k;
  for (k = 0; k < n; k++) {
    int p = k;
    double best = fabs(A[k + (size_t)n * k]);
    for (i = k + 1; i < n; i++)
      if (fabs(A[i + (size_t)n * k]) > best) { best = fabs(A[i + (size_t)n * k]); p = i; }
    if (!(best > 0.0) || !isfinite(best)) return -1;
    piv[k] = p;
    if (p != k) swap_rows(A, n, k, p);
    for (i = k + 1; i < n; i++) {
      double f = A[i + (size_t)n * k] / A[k + (size_t)n * k];
      A[i + (size_t)n * k] = f;
      for (j = k + 1; j < n; j++) A[i + (size_t)n * j] -= f * A[k + (size_t)n * j];
    }
  }
  return 0;
}

void cosim_lu_solve(const double *A, int n, const int *piv, double *b) {
  int i, j;
  for (i = 0; i < n; i++) {
    int p = piv[i];
    if (p != i) { double tmp = b[i]; b[i] = b[p]; b[p] = tmp; }
  }
  for (i = 0; i < n; i++)
    for (j = 0; j < i; j++) b[i] -= A[i + (size_t)n * j] * b[j];
  for (i = n - 1; i >= 0; i--) {
    for (j = i + 1; j < n; j++) b[i] -= A[i + (size_t)n * j] * b[j];
    b[i] /= A[i + (size_t)n * i];
  }
}
