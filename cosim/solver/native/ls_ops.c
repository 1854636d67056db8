/*
 * ls_ops.c -- custom SUNLinearSolver objects (see ls_ops.h).
 */
#include <string.h>

#include "ls_ops.h"

struct slots { int ops, gettype, initialize, setup, solve, lastflag, space, free; };

typedef struct { void *content; } generic_ls;

/* the slots of the operations we provide, found in a band solver's table */
static int find_slots(SUNContext sunctx, struct slots *sl) {
  N_Vector y = N_VNew_Serial(1, sunctx);
  SUNMatrix A = y ? SUNBandMatrix(1, 0, 0, sunctx) : NULL;
  SUNLinearSolver B = A ? SUNLinSol_Band(y, A, sunctx) : NULL;
  int i, ok = 0;
  memset(sl, 0xff, sizeof(*sl));   /* -1 */
  if (B) {
    void **obj = (void **)B, **ops;
    for (i = 2; i < 6; i++)
      if (obj[i] == (void *)sunctx) { sl->ops = i - 1; break; }
    ops = sl->ops > 0 ? (void **)obj[sl->ops] : NULL;
    for (i = 0; ops && i < 32; i++) {       /* `free` is the table's last slot in every SUNDIALS 7 */
      void *f = ops[i];
      if (f == (void *)SUNLinSolGetType_Band) sl->gettype = i;
      else if (f == (void *)SUNLinSolInitialize_Band) sl->initialize = i;
      else if (f == (void *)SUNLinSolSetup_Band) sl->setup = i;
      else if (f == (void *)SUNLinSolSolve_Band) sl->solve = i;
      else if (f == (void *)SUNLinSolLastFlag_Band) sl->lastflag = i;
      else if (f == (void *)SUNLinSolSpace_Band) sl->space = i;
      else if (f == (void *)SUNLinSolFree_Band) { sl->free = i; break; }
    }
    ok = sl->gettype >= 0 && sl->initialize >= 0 && sl->setup >= 0 && sl->solve >= 0 &&
         sl->lastflag >= 0 && sl->space >= 0 && sl->free >= 0;
    SUNLinSolFree(B);
  }
  if (A) SUNMatDestroy(A);
  if (y) N_VDestroy(y);
  return ok;
}

SUNLinearSolver cosim_ls_make(SUNContext sunctx, void *content, const cosim_ls_ops *ops) {
  static int have = 0;
  static struct slots sl;
  SUNLinearSolver S;
  void **table;
  if (!have) { if (!find_slots(sunctx, &sl)) return NULL; have = 1; }
  S = SUNLinSolNewEmpty(sunctx);
  if (!S) return NULL;
  table = ((void ***)S)[sl.ops];
  table[sl.gettype] = (void *)ops->gettype;
  table[sl.initialize] = (void *)ops->initialize;
  table[sl.setup] = (void *)ops->setup;
  table[sl.solve] = (void *)ops->solve;
  table[sl.lastflag] = (void *)ops->lastflag;
  table[sl.space] = (void *)ops->space;
  table[sl.free] = (void *)ops->free;
  ((generic_ls *)S)->content = content;
  return S;
}

SUNErrCode cosim_ls_free(SUNLinearSolver S, void (*release)(void *content)) {
  if (!S) return 0;
  release(((generic_ls *)S)->content);
  ((generic_ls *)S)->content = NULL;
  SUNLinSolFreeEmpty(S);
  return 0;
}

void *cosim_ls_content(SUNLinearSolver S) { return ((generic_ls *)S)->content; }
