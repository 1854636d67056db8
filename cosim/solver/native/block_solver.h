/*
 * block_solver.h -- the bordered block-triangular direct linear solver (plan: cosim/solver/block_plan.py).
 *
 * The Newton matrix, permuted (rows by row_perm, columns by col_perm), is [[K, E], [F, G]]: K the
 * interior, block lower triangular with band diagonal blocks, G the small dense border. The
 * solver factors the diagonal blocks, forms the Schur complement S = G - F K^-1 E and solves
 * exactly (cosim/solver/block_plan.py explains the plan; its arrays are mirrored by ctypes in
 * cosim/solver/native/backend.py). The matrix IDA hands over is a CSC SUNSparseMatrix in the system's
 * pattern order, so entry q of the plan is value q of the matrix.
 */
#ifndef COSIM_BLOCK_SOLVER_H
#define COSIM_BLOCK_SOLVER_H

#include "sundials_decls.h"

typedef struct {
  int n, n_int, n_blocks, band_size, n_diag, n_low, n_e, n_ecols, n_f, n_g;
  const int *row_perm, *col_perm;                   /* n each */
  const int *block_start, *block_mu, *block_ml, *block_off;   /* n_blocks (+1 for start) */
  const int *diag_q, *diag_off;                     /* n_diag */
  const int *low_ptr, *low_col, *low_q;             /* n_int + 1, n_low, n_low */
  const int *e_row, *e_col, *e_q, *e_cols;          /* n_e, n_e, n_e, n_ecols */
  const int *f_ptr, *f_col, *f_q;                   /* n - n_int + 1, n_f, n_f */
  const int *g_row, *g_col, *g_q;                   /* n_g */
  /* twins: block k may equal diag(twin_sr) D_t diag(twin_sc) for t = block_twin[k] >= 0 (checked on
     the values at each setup; then D_t's factors serve both) */
  const int *block_twin;                            /* n_blocks */
  const double *twin_sr, *twin_sc;                  /* n_int */
  const int *twin_ptr, *twin_off, *twin_ref;        /* n_blocks + 1; entries: storage offsets */
  const double *twin_scale;                         /* per entry: sr[row] * sc[col] */
} cosim_blockplan;

/* A SUNLinearSolver of type DIRECT for the plan (the plan must outlive it), or NULL (no memory,
   or this SUNDIALS build's solver operations could not be located). */
SUNLinearSolver cosim_block_solver(const cosim_blockplan *bp, SUNContext sunctx);

/* One setup and solve outside IDA (tests, diagnostics): x = A^-1 b, A given by its nnz values in
   the pattern's CSC order; 0, SUNLS_LUFACT_FAIL (singular) or -1 (no memory). */
int cosim_block_check(const cosim_blockplan *bp, int nnz, const double *values, const double *b,
                      double *x);

#endif
