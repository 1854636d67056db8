/*
 * ls_ops.h -- custom SUNLinearSolvers: an empty SUNDIALS solver object with our operations in its
 * table (the bordered block solver, block_solver.c; the dense solver, dense_solver.c).
 *
 * Layouts differ between SUNDIALS 7 builds (the wheel's object has a field between `content` and
 * `ops` that the v7.5 header lacks; 7.5 added `setoptions` to the table), so nothing is assumed
 * but `content` first: a band solver is made once, its `ops` found as the field before its
 * `sunctx`, and the table's slots by the addresses of the SUNLinSol*_Band functions in it.
 */
#ifndef COSIM_LS_OPS_H
#define COSIM_LS_OPS_H

#include "sundials_decls.h"

typedef struct {
  int (*gettype)(SUNLinearSolver S);
  SUNErrCode (*initialize)(SUNLinearSolver S);
  int (*setup)(SUNLinearSolver S, SUNMatrix A);
  int (*solve)(SUNLinearSolver S, SUNMatrix A, N_Vector x, N_Vector b, sunrealtype tol);
  sunindextype (*lastflag)(SUNLinearSolver S);
  SUNErrCode (*space)(SUNLinearSolver S, long int *lrw, long int *liw);
  SUNErrCode (*free)(SUNLinearSolver S);
} cosim_ls_ops;

/* A solver object with `content` and these operations, or NULL (no memory, or this SUNDIALS
   build's operations table could not be located). Its `free` is cosim_ls_free with the content's
   release function. */
SUNLinearSolver cosim_ls_make(SUNContext sunctx, void *content, const cosim_ls_ops *ops);

/* The usual `free` operation: release(content), then the empty object (0 for NULL). */
SUNErrCode cosim_ls_free(SUNLinearSolver S, void (*release)(void *content));

/* the object's content (its first field in every SUNDIALS 7 build) */
void *cosim_ls_content(SUNLinearSolver S);

#endif
