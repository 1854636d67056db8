/*
 * dense_solver.h -- the dense direct linear solver of small systems, SUNDIALS' own LU that skips
 * the factors' zeros in its solves.
 *
 * Setup factors the Newton matrix with SUNDlsMat_denseGETRF, exactly as SUNLinSol_Dense does, and
 * lists the nonzeros of each column of L and U. A solve then runs SUNDlsMat_denseGETRS's loops over
 * those entries only: the same operations on the same values in the same order, less the updates
 * b_i -= 0 * b_k, so the solution is SUNLinSol_Dense's bit for bit (up to the sign of a zero). A
 * lumped model's Jacobian is sparse (the crawler's 16 x 16 has 71 of 256 entries) and its solves,
 * one per Newton iteration, are latency bound: they were 28 % of the C time on the dense loops.
 */
#ifndef COSIM_DENSE_SOLVER_H
#define COSIM_DENSE_SOLVER_H

#include "sundials_decls.h"

/* A SUNLinearSolver of type DIRECT for an n x n SUNDenseMatrix, or NULL (no memory, or this
   SUNDIALS build's solver operations could not be located: use SUNLinSol_Dense then). */
SUNLinearSolver cosim_dense_solver(int n, SUNContext sunctx);

/* One factorization and solve outside IDA (tests): x = A^-1 b by this solver and, into x_ref, by
   SUNDlsMat_denseGETRS on the same factors. A is column-major (n * n), left unchanged. Returns 0,
   SUNLS_LUFACT_FAIL (singular) or -1 (no memory). */
int cosim_dense_check(int n, const double *a, const double *b, double *x, double *x_ref);

/* The LU of the FMU runtime's Newton solves (cosim/fmi/exporter/runtime/fmu_model.c): partial
   pivoting, row operations with f = a_ik / a_kk, in place on the column-major n x n A, pivots into
   piv. Not SUNDlsMat_denseGETRF's arithmetic (it multiplies by the reciprocal pivot and solves U by
   columns), so its bits differ: an exported FMU keeps these. 0, or -1 on a zero or non-finite pivot. */
int cosim_lu_factor(double *A, int n, int *piv);
/* b = A^-1 b from cosim_lu_factor's factors */
void cosim_lu_solve(const double *A, int n, const int *piv, double *b);

#endif
