/*
 * cosim native IDA driver: one IDA instance behind a handle.
 *
 *   cosim_create(problem) -> handle; cosim_start(h, y0, yp0, mode0) (consistent initial
 *   conditions); cosim_advance(h, ...) in chunks of output rows (and event-log entries) until
 *   COSIM_FINISHED or a failure; cosim_get_state / cosim_set_params / cosim_start again to
 *   reset; cosim_outputs_rows to evaluate outputs on stored rows; cosim_free.
 *
 * The loop: IDASetStopTime(min(next time event, t_end)); IDASolve(t_k, IDA_NORMAL);
 * IDAClearStopTime. At a root the fired events' actions are applied from the event table (mode
 * transitions, state resets, external-block updates; events.c interprets the table); at a stop on
 * a time event its actions are applied. After any change, and at every time event, IDA is re-initialised consistently
 * (IDAReInit + IDACalcIC(IDA_YA_YDP_INIT)). The Python reference (cosim/solver/reference.py)
 * makes the same calls in the same order.
 *
 * The generated model (cosim_model.h) is linked in; external blocks are reached through
 * function pointers. The scikit-sundae wheel ships no SUNDIALS headers, so every SUNDIALS
 * type and function used is declared by hand in sundials_decls.h (SUNDIALS 7.x, double
 * precision, 32-bit sunindextype, no MPI).
 *
 * Compile with events.c, block_solver.c, dense_solver.c and ls_ops.c:
 *   gcc -O2 -fPIC -shared -ffp-contract=off -std=c99 ...
 */
#include <math.h>
#include <float.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "ida_driver.h"
#include "dense_solver.h"

/* ------------------------------------------------------------------ */
/* Blocks                                                              */
/* ------------------------------------------------------------------ */
static const char *block_message(const cosim_block *B) {
  const char *m = B->message ? B->message(B->self) : NULL;
  return m ? m : "";
}

static void gather(cosim_handle *h, const cosim_block *b, const double *y, const double *yp) {
  int d;
  for (d = 0; d < b->n_dep; d++) {
    int j = b->dep[d];
    h->bx[d] = y[j] * h->nominal[j];
    h->bxp[d] = yp[j] * h->nominal[j];
  }
}

static int blocks_residual(cosim_handle *h, double t, const double *y, const double *yp,
                           double *res) {
  int b, k;
  for (b = 0; b < h->pb.n_blocks; b++) {
    const cosim_block *B = h->pb.blocks[b];
    gather(h, B, y, yp);
    if (B->residual(B->self, t, h->bx, h->bxp, h->br) != 0) {
      h->st.fail_block = b;
      return -1;
    }
    for (k = 0; k < B->n_rows; k++) res[B->rows[k]] = h->br[k] / h->row_nominal[B->rows[k]];
  }
  return 0;
}

static int blocks_jacobian(cosim_handle *h, double t, double cj, const double *y,
                           const double *yp) {
  int b, k, d;
  for (b = 0; b < h->pb.n_blocks; b++) {
    const cosim_block *B = h->pb.blocks[b];
    const int *slot = h->pb.block_jac + h->block_jac_off[b];
    int nr = B->n_rows;
    gather(h, B, y, yp);
    if (B->jacobian) {
      if (B->jacobian(B->self, t, h->bx, h->bxp, cj, h->bJ) != 0) { h->st.fail_block = b; return -1; }
    } else {
      /* finite differences over the declared dependencies: perturbing x by dx and xp by
         cj*dx at once gives dF/dx + cj dF/dxp in one evaluation per column */
      if (B->residual(B->self, t, h->bx, h->bxp, h->br) != 0) { h->st.fail_block = b; return -1; }
      for (d = 0; d < B->n_dep; d++) {
        double x0 = h->bx[d], xp0 = h->bxp[d];
        double scale = fabs(x0) > h->nominal[B->dep[d]] ? fabs(x0) : h->nominal[B->dep[d]];
        double dx = sqrt(DBL_EPSILON) * scale;
        double *col = h->bJ + (size_t)nr * d;
        h->bx[d] = x0 + dx;
        h->bxp[d] = xp0 + cj * dx;
        if (B->residual(B->self, t, h->bx, h->bxp, col) != 0) { h->st.fail_block = b; return -1; }
        for (k = 0; k < nr; k++) col[k] = (col[k] - h->br[k]) / dx;
        h->bx[d] = x0;
        h->bxp[d] = xp0;
      }
    }
    for (d = 0; d < B->n_dep; d++)
      for (k = 0; k < nr; k++)
        h->jv[slot[k + nr * d]] += h->bJ[k + nr * d] * h->nominal[B->dep[d]] /
                                   h->row_nominal[B->rows[k]];
  }
  return 0;
}

/* ------------------------------------------------------------------ */
/* Callbacks                                                           */
/* ------------------------------------------------------------------ */
/* The whole model at a point: the generated functions, then the external blocks. Used by the
   IDA callbacks and by the evaluation entry points alike. */
static int model_residual(cosim_handle *h, double t, const double *y, const double *yp, double *res) {
  cosim_residual(&h->ctx, t, y, yp, res);
  return h->pb.n_blocks ? blocks_residual(h, t, y, yp, res) : 0;
}

/* fills h->jv (the pattern's nnz values) */
static int model_jacobian(cosim_handle *h, double t, const double *y, const double *yp, double cj) {
  memset(h->jv, 0, sizeof(double) * (size_t)(h->pb.nnz > 0 ? h->pb.nnz : 1));
  cosim_jacobian(&h->ctx, t, y, yp, cj, h->jv);
  return h->pb.n_blocks ? blocks_jacobian(h, t, cj, y, yp) : 0;
}

static int model_events(cosim_handle *h, double t, const double *y, const double *yp, double *g) {
  int b, off = h->n_gen_events;
  cosim_events(&h->ctx, t, y, yp, g);
  for (b = 0; b < h->pb.n_blocks; b++) {
    const cosim_block *B = h->pb.blocks[b];
    if (B->n_ev == 0) continue;
    gather(h, B, y, yp);
    if (B->events(B->self, t, h->bx, h->bxp, g + off) != 0) { h->st.fail_block = b; return -1; }
    off += B->n_ev;
  }
  return 0;
}

static int res_wrapper(sunrealtype t, N_Vector yy, N_Vector yp, N_Vector rr, void *ud) {
  return model_residual((cosim_handle *)ud, t, N_VGetArrayPointer(yy), N_VGetArrayPointer(yp),
                        N_VGetArrayPointer(rr)) == 0 ? 0 : -1;
}

static int jac_wrapper(sunrealtype t, sunrealtype cj, N_Vector yy, N_Vector yp, N_Vector rr,
                       SUNMatrix J, void *ud, N_Vector t1, N_Vector t2, N_Vector t3) {
  cosim_handle *h = (cosim_handle *)ud;
  const cosim_problem *pb = &h->pb;
  int j, q;
  (void)rr; (void)t1; (void)t2; (void)t3;
  h->nl_rate_ss = 20.0;   /* IDA's own test restarts its rate estimate with a new iteration matrix */
  if (model_jacobian(h, t, N_VGetArrayPointer(yy), N_VGetArrayPointer(yp), cj) != 0) return -1;
  if (pb->linsol == 3) {   /* the block solver reads the values in pattern order */
    memcpy(SUNSparseMatrix_Data(J), h->jv, sizeof(double) * (size_t)pb->nnz);
    return 0;
  }
  if (pb->linsol == 2) {
    sunindextype *cp = SUNSparseMatrix_IndexPointers(J), *ri = SUNSparseMatrix_IndexValues(J);
    for (j = 0; j <= pb->n; j++) cp[j] = pb->colptr[j];
    for (q = 0; q < pb->nnz; q++) ri[q] = pb->rowidx[q];
    memcpy(SUNSparseMatrix_Data(J), h->jv, sizeof(double) * (size_t)pb->nnz);
    return 0;
  }
  SUNMatZero(J);
  if (pb->linsol == 1) {
    for (j = 0; j < pb->n; j++) {
      double *col = SUNBandMatrix_Column(J, j);
      for (q = pb->colptr[j]; q < pb->colptr[j + 1]; q++) col[pb->rowidx[q] - j] = h->jv[q];
    }
    return 0;
  }
  {
    double *data = SUNDenseMatrix_Data(J);
    for (j = 0; j < pb->n; j++)
      for (q = pb->colptr[j]; q < pb->colptr[j + 1]; q++)
        data[(size_t)j * pb->n + pb->rowidx[q]] = h->jv[q];
  }
  return 0;
}

static int root_wrapper(sunrealtype t, N_Vector yy, N_Vector yp, sunrealtype *g, void *ud) {
  return model_events((cosim_handle *)ud, t, N_VGetArrayPointer(yy), N_VGetArrayPointer(yp), g) == 0 ? 0 : -1;
}

static void err_handler(int line, const char *func, const char *file, const char *msg,
                        SUNErrCode err_code, void *ud, SUNContext ctx) {
  cosim_stats *st = (cosim_stats *)ud;
  (void)line; (void)file; (void)ctx;
  snprintf(st->message, sizeof(st->message), "[%s, error %d] %s", func ? func : "?",
           (int)err_code, msg ? msg : "");
}

/* ------------------------------------------------------------------ */
/* Helpers                                                             */
/* ------------------------------------------------------------------ */
static void add_counters(cosim_handle *h) {
  long v;
  void *mem = h->mem;
  cosim_stats *st = &h->st;
  v = 0; IDAGetNumSteps(mem, &v); st->steps += v;
  v = 0; IDAGetNumResEvals(mem, &v); st->res_evals += v;
  v = 0; IDAGetNumJacEvals(mem, &v); st->jac_evals += v;
  v = 0; IDAGetNumLinResEvals(mem, &v); st->lin_res_evals += v;
  v = 0; IDAGetNumNonlinSolvIters(mem, &v); st->nonlin_iters += v;
  v = 0; IDAGetNumNonlinSolvConvFails(mem, &v); st->nonlin_conv_fails += v;
  v = 0; IDAGetNumErrTestFails(mem, &v); st->err_test_fails += v;
  v = 0; IDAGetNumGEvals(mem, &v); st->root_evals += v;
  h->counted = 1;
}

/* argmax_i |ele_i * ewt_i|; the first NaN wins (like numpy.argmax). */
static int failing_variable(cosim_handle *h) {
  double *e, *w, best = -1.0;
  int i, arg = -1;
  if (IDAGetEstLocalErrors(h->mem, h->ele) < 0) return -1;
  if (IDAGetErrWeights(h->mem, h->ewt) < 0) return -1;
  e = N_VGetArrayPointer(h->ele);
  w = N_VGetArrayPointer(h->ewt);
  for (i = 0; i < h->pb.n; i++) {
    double v = fabs(e[i] * w[i]);
    if (v != v) return i;
    if (v > best) { best = v; arg = i; }
  }
  return arg;
}

static double t_row(const cosim_handle *h, long k) {
  return k >= h->pb.n_out - 1 ? h->pb.t_end : h->pb.t0 + (double)k * h->pb.dt;
}

static int fail(cosim_handle *h, int status, double t, const char *what) {
  char sm[512];
  memcpy(sm, h->st.message, sizeof(sm));
  sm[sizeof(sm) - 1] = 0;
  if (what)
    snprintf(h->st.message, sizeof(h->st.message), "%s at t=%.17g: %.400s", what, t, sm);
  h->st.t_fail = t;
  h->st.status = status;
  h->finished = 1;
  return status;
}


/* ------------------------------------------------------------------ */
/* Events: the table's interpreter (events.c) on the handle's state    */
/* ------------------------------------------------------------------ */
static cosim_event_point here(cosim_handle *h, double t) {
  cosim_event_point at;
  at.t = t;
  at.y = N_VGetArrayPointer(h->yy);
  at.yp = N_VGetArrayPointer(h->yp);
  return at;
}

/* an action's external block: its event update on its dependencies' physical values */
static int block_update(void *owner, int b, const cosim_event_point *at) {
  cosim_handle *h = (cosim_handle *)owner;
  const cosim_block *B = h->pb.blocks[b];
  int d, bchanged = 0, rc;
  gather(h, B, at->y, at->yp);
  rc = B->event_update(B->self, at->t, h->bx, &bchanged);
  if (rc == COSIM_BLOCK_TERMINATE && h->term_block < 0) {   /* the run ends here, completed */
    h->term_block = b;
    rc = 0;
  }
  if (rc != 0) {
    h->st.fail_block = b;
    snprintf(h->st.message, sizeof(h->st.message), "external block %d: event update failed: %.400s", b,
             block_message(B));
    return -1;
  }
  if (!bchanged) return 0;
  for (d = 0; d < B->n_dep; d++) at->y[B->dep[d]] = h->bx[d] / h->nominal[B->dep[d]];
  return 1;
}

/* a logged event into the chunk's event buffers */
static void log_into_chunk(void *owner, int ev, int dir, double t, int changed) {
  cosim_chunk *c = ((cosim_handle *)owner)->chunk;
  (void)changed;
  c->ev_t[c->n_ev] = t;
  c->ev_i[c->n_ev] = ev;
  c->ev_d[c->n_ev] = dir;
  c->n_ev++;
}

static int events_init(cosim_handle *h) {
  const cosim_problem *pb = &h->pb;
  cosim_event_table *T = &h->evt;
  cosim_interp *E = &h->ev;
  T->n_root = pb->n_events;
  T->ev_action = pb->ev_action;
  T->n_time = pb->n_time_events;
  T->te_time = pb->te_time;
  T->te_action = pb->te_action;
  T->act_slot = pb->act_slot;
  T->act_trans_start = pb->act_trans_start;
  T->act_trans_count = pb->act_trans_count;
  T->trans_from = pb->trans_from;
  T->trans_to = pb->trans_to;
  T->act_reset = pb->act_reset;
  T->act_block = pb->act_block;
  T->act_chatter = pb->act_chatter;
  E->table = T;
  E->ctx = &h->ctx;
  E->mode = h->mode;
  E->max_events = pb->max_events;
  E->block_update = block_update;
  E->logged = log_into_chunk;
  E->owner = h;
  E->message = h->st.message;
  E->message_size = sizeof(h->st.message);
  return cosim_events_init(E, pb->n_chatter, pb->chatter_warn, pb->chatter_max, pb->chatter_window);
}

/* what the interpreter counted, into the statistics */
static void events_into_stats(const cosim_interp *E, cosim_stats *st) {
  st->n_events = E->n_events;
  st->spurious_roots = E->spurious;
  st->time_events = E->time_events;
  st->warn_event = E->warn_event;
  st->warn_time = E->warn_time;
  st->fail_event = E->fail_event;
}

/* IDAReInit + IDACalcIC at t from yy, yp. IDACalcIC's Newton iteration (with a line search) uses the
   fictitious step tout1 - t; where it fails (a valve event jumping the feet's rates), the same
   initialisation is tried with that step 100 times longer, then 100 times shorter: the iteration
   matrix differs, the consistent values it seeks do not (the reference backend does the same). */
static const double IC_STEP_SCALES[] = COSIM_IC_STEP_SCALES;

static int consistent_ic(cosim_handle *h, double t) {
  int flag = -1, i;
  for (i = 0; i < COSIM_IC_STEP_COUNT; i++) {
    flag = IDAReInit(h->mem, t, h->yy, h->yp);
    h->counted = 0;
    h->nl_rate_ss = 20.0;
    if (flag >= 0) flag = IDACalcIC(h->mem, IDA_YA_YDP_INIT, t + h->pb.calc_init_dt * IC_STEP_SCALES[i]);
    if (flag >= 0) flag = IDAGetConsistentIC(h->mem, h->yy, h->yp);
    if (flag >= 0) {
      if (i > 0) h->st.message[0] = 0;   /* the failed attempt's message */
      return flag;
    }
    if (i < 2) h->st.ic_retries++;
  }
  return flag;
}

int cosim_reinit(cosim_handle *h, double t) {
  add_counters(h);
  h->st.reinits++;
  return consistent_ic(h, t);
}

/* ------------------------------------------------------------------ */
/* Creation                                                            */
/* ------------------------------------------------------------------ */
void cosim_free(cosim_handle *h) {
  if (!h) return;
  if (h->mem) IDAFree(&h->mem);
  if (h->LS) SUNLinSolFree(h->LS);
  if (h->NLS) SUNNonlinSolFree(h->NLS);
  if (h->A) SUNMatDestroy(h->A);
  if (h->yy) N_VDestroy(h->yy);
  if (h->yp) N_VDestroy(h->yp);
  if (h->atol) N_VDestroy(h->atol);
  if (h->idv) N_VDestroy(h->idv);
  if (h->ele) N_VDestroy(h->ele);
  if (h->ewt) N_VDestroy(h->ewt);
  free(h->p); free(h->nominal); free(h->row_nominal); free(h->jv);
  free(h->bx); free(h->bxp); free(h->br); free(h->bJ); free(h->bg);
  free(h->mode); free(h->rootsfound); free(h->block_jac_off); free(h->ck_y); free(h->ck_yp);
  cosim_events_free(&h->ev);
  if (h->sctx) SUNContext_Free(&h->sctx);
  free(h);
}

static size_t at_least1(int k) { return (size_t)(k > 0 ? k : 1); }

static int bad_input(cosim_stats *st, const char *message) {
  snprintf(st->message, sizeof(st->message), "%s", message);
  st->status = COSIM_BAD_INPUT;
  return -1;
}

static int check_dimensions(const cosim_problem *pb, cosim_stats *st) {
  if (pb->n <= 0 || pb->n_out < 1 || pb->n_events < 0 || pb->n_modes < 0 || pb->nnz < 0 ||
      pb->linsol < 0 || pb->linsol > 3 || pb->n_blocks < 0)
    return bad_input(st, "invalid problem dimensions");
  return 0;
}

/* the blocks' Jacobian offsets and largest sizes; the generated events are those before theirs */
static int size_blocks(cosim_handle *h, cosim_stats *st) {
  const cosim_problem *pb = &h->pb;
  int b;
  h->n_gen_events = pb->n_events;
  h->bmax_rows = h->bmax_dep = 1;
  for (b = 0; b < pb->n_blocks; b++) {
    const cosim_block *B = pb->blocks[b];
    if (!B || !B->residual || B->n_rows < 0 || B->n_dep < 0 || (B->n_ev > 0 && !B->events)) {
      snprintf(st->message, sizeof(st->message), "invalid external block %d", b);
      st->status = COSIM_BAD_INPUT;
      return -1;
    }
    h->n_gen_events -= B->n_ev;
    if (b + 1 < pb->n_blocks) h->block_jac_off[b + 1] = h->block_jac_off[b] + B->n_rows * B->n_dep;
    if (B->n_rows > h->bmax_rows) h->bmax_rows = B->n_rows;
    if (B->n_dep > h->bmax_dep) h->bmax_dep = B->n_dep;
  }
  return 0;
}

/* the handle's own copies and scratch (NULL where memory ran out) */
static int alloc_arrays(cosim_handle *h) {
  const cosim_problem *pb = &h->pb;
  int n = pb->n;
  h->p = (double *)calloc(at_least1(pb->n_params), sizeof(double));
  h->nominal = (double *)malloc(sizeof(double) * (size_t)n);
  h->row_nominal = (double *)malloc(sizeof(double) * (size_t)n);
  h->jv = (double *)calloc(at_least1(pb->nnz), sizeof(double));
  h->mode = (int *)calloc(at_least1(pb->n_modes), sizeof(int));
  h->rootsfound = (int *)calloc(at_least1(pb->n_events), sizeof(int));
  h->block_jac_off = (int *)calloc(at_least1(pb->n_blocks), sizeof(int));
  if (!h->p || !h->nominal || !h->row_nominal || !h->jv || !h->mode || !h->rootsfound || !h->block_jac_off)
    return -1;
  if (pb->n_params > 0) memcpy(h->p, pb->p, sizeof(double) * (size_t)pb->n_params);
  memcpy(h->nominal, pb->nominal, sizeof(double) * (size_t)n);
  memcpy(h->row_nominal, pb->row_nominal, sizeof(double) * (size_t)n);
  return 0;
}

static int alloc_scratch(cosim_handle *h) {
  int n = h->pb.n;
  h->ck_y = (double *)malloc(sizeof(double) * at_least1(n));
  h->ck_yp = (double *)malloc(sizeof(double) * at_least1(n));
  h->bx = (double *)malloc(sizeof(double) * (size_t)h->bmax_dep);
  h->bxp = (double *)malloc(sizeof(double) * (size_t)h->bmax_dep);
  h->br = (double *)malloc(sizeof(double) * (size_t)h->bmax_rows);
  h->bJ = (double *)malloc(sizeof(double) * (size_t)h->bmax_rows * h->bmax_dep);
  return h->ck_y && h->ck_yp && h->bx && h->bxp && h->br && h->bJ ? 0 : -1;
}

static void context_init(cosim_handle *h) {
  h->ctx.p = h->p;
  h->ctx.mode = h->mode;
  h->ctx.nominal = h->nominal;
  h->ctx.row_nominal = h->row_nominal;
  h->ctx.elements = h->pb.elements;
  h->ctx.n_kinds = h->pb.n_kinds;
  h->ctx.n = h->pb.n;
}

/* the SUNDIALS context and vectors */
static int sundials_init(cosim_handle *h) {
  int n = h->pb.n;
  if (SUNContext_Create(SUN_COMM_NULL, &h->sctx) != 0 || !h->sctx) return -1;
  SUNContext_ClearErrHandlers(h->sctx);
  SUNContext_PushErrHandler(h->sctx, err_handler, (void *)&h->st);
  h->yy = N_VNew_Serial(n, h->sctx);
  h->yp = N_VNew_Serial(n, h->sctx);
  h->atol = N_VNew_Serial(n, h->sctx);
  h->idv = N_VNew_Serial(n, h->sctx);
  h->ele = N_VNew_Serial(n, h->sctx);
  h->ewt = N_VNew_Serial(n, h->sctx);
  if (!h->yy || !h->yp || !h->atol || !h->idv || !h->ele || !h->ewt) return -1;
  memcpy(N_VGetArrayPointer(h->atol), h->pb.atol, sizeof(double) * (size_t)n);
  memcpy(N_VGetArrayPointer(h->idv), h->pb.id, sizeof(double) * (size_t)n);
  return 0;
}

/* the block solver's CSC matrix in the system's pattern */
static int block_solver_init(cosim_handle *h, cosim_stats *st) {
  const cosim_problem *pb = &h->pb;
  sunindextype *cp, *ri;
  int j, n = pb->n;
  if (!pb->bplan || pb->bplan->n != n) {
    snprintf(st->message, sizeof(st->message), "block solver: no plan for %d unknowns", n);
    st->status = COSIM_BAD_INPUT;
    return 1;
  }
  if (!(h->A = SUNSparseMatrix(n, n, pb->nnz > 0 ? pb->nnz : 1, CSC_MAT, h->sctx))) return -1;
  cp = SUNSparseMatrix_IndexPointers(h->A);
  ri = SUNSparseMatrix_IndexValues(h->A);
  for (j = 0; j <= n; j++) cp[j] = pb->colptr[j];
  for (j = 0; j < pb->nnz; j++) ri[j] = pb->rowidx[j];
  h->LS = cosim_block_solver(pb->bplan, h->sctx);
  return h->LS ? 0 : -1;
}

/* the matrix and linear solver of pb->linsol: 0, -1 out of memory, 1 bad input (st says why) */
static int linear_solver_init(cosim_handle *h, cosim_stats *st) {
  const cosim_problem *pb = &h->pb;
  int n = pb->n;
  if (pb->linsol == 1) {
    h->A = SUNBandMatrix(n, pb->mu, pb->ml, h->sctx);
    if (h->A) h->LS = SUNLinSol_Band(h->yy, h->A, h->sctx);
  } else if (pb->linsol == 3) {
    return block_solver_init(h, st);
  } else if (pb->linsol == 2) {
    h->A = SUNSparseMatrix(n, n, pb->nnz > 0 ? pb->nnz : 1, CSC_MAT, h->sctx);
    if (h->A) h->LS = SUNLinSol_SuperLUMT(h->yy, h->A, pb->nthreads > 0 ? pb->nthreads : 1, h->sctx);
    if (h->LS) SUNLinSol_SuperLUMTSetOrdering(h->LS, pb->ordering);
  } else {
    h->A = SUNDenseMatrix(n, n, h->sctx);
    /* SUNDIALS' own LU, solved over its nonzeros (dense_solver.h); its dense solver if this build's
       operations table could not be located */
    if (h->A) h->LS = cosim_dense_solver(n, h->sctx);
    if (h->A && !h->LS) h->LS = SUNLinSol_Dense(h->yy, h->A, h->sctx);
  }
  return h->A && h->LS ? 0 : -1;
}

static cosim_handle *no_memory(cosim_handle *h, cosim_stats *st) {
  snprintf(st->message, sizeof(st->message), "memory allocation failed");
  st->status = COSIM_NO_MEMORY;
  cosim_free(h);
  return NULL;
}

/* Creates the IDA instance; the problem's arrays must outlive the handle, except p, nominal
   and row_nominal, which are copied (cosim_set_params replaces them). */
cosim_handle *cosim_create(const cosim_problem *pb, cosim_stats *st) {
  cosim_handle *h;
  int rc;
  memset(st, 0, sizeof(*st));
  if (check_dimensions(pb, st) != 0) return NULL;
  h = (cosim_handle *)calloc(1, sizeof(cosim_handle));
  if (!h) { st->status = COSIM_NO_MEMORY; return NULL; }
  h->pb = *pb;
  h->st.fail_var = h->st.fail_event = h->st.warn_event = h->st.fail_block = -1;
  h->st.t_fail = h->st.warn_time = NAN;
  if (alloc_arrays(h) != 0 || events_init(h) != 0) return no_memory(h, st);
  if (size_blocks(h, st) != 0) { cosim_free(h); return NULL; }
  if (alloc_scratch(h) != 0) return no_memory(h, st);
  context_init(h);
  if (sundials_init(h) != 0) return no_memory(h, st);
  rc = linear_solver_init(h, st);
  if (rc > 0) { cosim_free(h); return NULL; }
  if (rc < 0 || !(h->mem = IDACreate(h->sctx))) return no_memory(h, st);
  memcpy(st, &h->st, sizeof(*st));
  return h;
}

void cosim_get_stats(cosim_handle *h, cosim_stats *out) {
  cosim_stats saved = h->st;
  if (h->started && !h->counted && h->mem) {  /* add the live counters of this IDA segment */
    add_counters(h);
    *out = h->st;
    h->st = saved;
    h->counted = 0;
  } else {
    *out = saved;
  }
  events_into_stats(&h->ev, out);
}

/* new parameter values (same structure); takes effect at once: call cosim_start to restart */
int cosim_set_params(cosim_handle *h, const double *p, const double *nominal,
                     const double *row_nominal) {
  if (h->pb.n_params > 0) memcpy(h->p, p, sizeof(double) * (size_t)h->pb.n_params);
  memcpy(h->nominal, nominal, sizeof(double) * (size_t)h->pb.n);
  memcpy(h->row_nominal, row_nominal, sizeof(double) * (size_t)h->pb.n);
  return 0;
}

/* ------------------------------------------------------------------ */
/* Start                                                               */
/* ------------------------------------------------------------------ */
static void reset_run(cosim_handle *h) {
  memset(&h->st, 0, sizeof(h->st));
  h->st.fail_var = h->st.fail_event = h->st.warn_event = h->st.fail_block = -1;
  h->st.t_fail = h->st.warn_time = h->st.recovery_time = NAN;
  h->t_recovered = h->pb.t0;   /* a failure at the start itself is not recovered (no progress) */
  h->term_block = -1;
  cosim_events_restart(&h->ev);
  h->k = 0;
  h->te_next = 0;
  h->finished = 0;
}

/* the blocks' own initial values (their start functions) */
static int blocks_start(cosim_handle *h) {
  const cosim_problem *pb = &h->pb;
  int b, d, bchanged;
  double *y = N_VGetArrayPointer(h->yy);
  for (b = 0; b < pb->n_blocks; b++) {
    const cosim_block *B = pb->blocks[b];
    if (!B->start) continue;
    bchanged = 0;
    gather(h, B, y, N_VGetArrayPointer(h->yp));
    if (B->start(B->self, pb->t0, h->bx, &bchanged) != 0) {
      h->st.fail_block = b;
      snprintf(h->st.message, sizeof(h->st.message), "%.400s", block_message(B));
      return fail(h, COSIM_BLOCK_FAILED, pb->t0, "external block start failed");
    }
    if (bchanged)
      for (d = 0; d < B->n_dep; d++) y[B->dep[d]] = h->bx[d] / h->nominal[B->dep[d]];
  }
  return 0;
}

/* Newton convergence test of IDA's corrector where [solver] newton_rate_floor > 0: IDA's own test
   (converged when ss |del| <= tol, ss = rate / (1 - rate) from the iteration's contraction rate,
   diverging when rate > 0.9), except that ss is never taken below the floor. IDA carries ss from the
   previous step into the next step's first iteration, so after an easy step (ss ~ 1e-3) a first
   correction of hundreds of tolerances passes; where an algebraic unknown must jump (a foot breaking
   away: Newton crawls up the friction law's saturation at a rate of ~0.8) the corrector accepts an
   unconverged point, and from it no step size converges (benchmarks/robustness.py, docs/verification.md). */
static int conv_test(SUNNonlinearSolver NLS, N_Vector ycor, N_Vector del, sunrealtype tol, N_Vector ewt,
                     void *data) {
  cosim_handle *h = (cosim_handle *)data;
  double delnrm = N_VWrmsNorm(del, ewt), floor_ss = h->pb.newton_rate_floor;
  int m = 0;
  (void)ycor;
  SUNNonlinSolGetCurIter(NLS, &m);
  if (m == 0) {
    h->nl_oldnrm = delnrm;
    if (delnrm <= 1e-4 * tol) return 0;   /* the predictor was already the solution */
  } else {
    double rate = pow(delnrm / h->nl_oldnrm, 1.0 / m);
    if (rate > 0.9) return SUN_NLS_CONV_RECVR;
    h->nl_rate_ss = rate / (1.0 - rate);
  }
  return (h->nl_rate_ss > floor_ss ? h->nl_rate_ss : floor_ss) * delnrm <= tol ? 0 : SUN_NLS_CONTINUE;
}

/* IDA's setup, once per handle */
static int ida_setup(cosim_handle *h) {
  const cosim_problem *pb = &h->pb;
  int flag;
#define CHECK(call)                                                             \
  do {                                                                          \
    flag = (call);                                                              \
    if (flag < 0) {                                                             \
      if (!h->st.message[0])                                                    \
        snprintf(h->st.message, sizeof(h->st.message), "%s failed (%d)", #call, flag); \
      h->st.status = flag;                                                      \
      h->finished = 1;                                                          \
      return flag;                                                              \
    }                                                                           \
  } while (0)
  CHECK(IDASetUserData(h->mem, (void *)h));
  CHECK(IDAInit(h->mem, res_wrapper, pb->t0, h->yy, h->yp));
  CHECK(IDASVtolerances(h->mem, pb->rtol, h->atol));
  CHECK(IDASetLinearSolver(h->mem, h->LS, h->A));
  CHECK(IDASetJacFn(h->mem, jac_wrapper));
  if (pb->newton_rate_floor > 0.0) {   /* else IDA's own Newton solver and test, untouched */
    if (!(h->NLS = SUNNonlinSol_Newton(h->yy, h->sctx))) CHECK(IDA_MEM_FAIL);
    CHECK(IDASetNonlinearSolver(h->mem, h->NLS));
    CHECK(SUNNonlinSolSetConvTestFn(h->NLS, conv_test, h));
    /* and IDACalcIC's Newton more room than its 10 iterations x 4 Jacobians x 5 steps: the valve's
       events re-initialise the feet at rtol 1e-8 where those run out (benchmarks/robustness.py) */
    CHECK(IDASetMaxNumItersIC(h->mem, 30));
    CHECK(IDASetMaxNumJacsIC(h->mem, 10));
    CHECK(IDASetMaxNumStepsIC(h->mem, 20));
  }
  CHECK(IDASetMaxNonlinIters(h->mem, pb->max_nonlin_iters));
  CHECK(IDASetMaxConvFails(h->mem, pb->max_conv_fails));
  if (pb->nonlin_conv_coef > 0.0) CHECK(IDASetNonlinConvCoef(h->mem, pb->nonlin_conv_coef));
  if (pb->n_events > 0) {
    CHECK(IDARootInit(h->mem, pb->n_events, root_wrapper));
    CHECK(IDASetRootDirection(h->mem, (int *)pb->ev_direction));
  }
  CHECK(IDASetId(h->mem, h->idv));
  CHECK(IDASetInitStep(h->mem, pb->first_step));
  CHECK(IDASetMinStep(h->mem, pb->min_step));
  CHECK(IDASetMaxStep(h->mem, pb->max_step));
  CHECK(IDASetMaxOrd(h->mem, pb->max_order));
  CHECK(IDASetMaxNumSteps(h->mem, pb->max_num_steps));
#undef CHECK
  h->started = 1;
  return 0;
}

int cosim_start_resume(cosim_handle *h, const double *y0, const double *yp0, const int *mode0,
                       int te_next) {
  const cosim_problem *pb = &h->pb;
  int flag, n = pb->n;
  reset_run(h);
  memcpy(N_VGetArrayPointer(h->yy), y0, sizeof(double) * (size_t)n);
  memcpy(N_VGetArrayPointer(h->yp), yp0, sizeof(double) * (size_t)n);
  if (pb->n_modes > 0) memcpy(h->mode, mode0, sizeof(int) * (size_t)pb->n_modes);
  if ((flag = blocks_start(h)) != 0) return flag;
  if (te_next > 0) {
    h->te_next = te_next;
  } else {   /* time events at or before t0 act on the initial state */
    cosim_event_point at = here(h, pb->t0);
    int ignored = 0;
    cosim_time_events_handle(&h->ev, &h->te_next, pb->t0, INFINITY, &at, 0, &ignored);
  }
  if (!h->started && (flag = ida_setup(h)) < 0) return flag;
  h->counted = 0;
  flag = consistent_ic(h, pb->t0);
  if (flag < 0) return fail(h, COSIM_INIT_FAILED, pb->t0, "consistent initialisation failed");
  h->st.t = pb->t0;
  return 0;
}

/* (Re)start at t0 from y0, yp0, mode0: setup on first call, IDAReInit afterwards, then the
   time events at or before t0 and IDACalcIC. Counters and the event log restart. */
int cosim_start(cosim_handle *h, const double *y0, const double *yp0, const int *mode0) {
  return cosim_start_resume(h, y0, yp0, mode0, 0);
}

/* ------------------------------------------------------------------ */
/* Advance                                                             */
/* ------------------------------------------------------------------ */
static void store(cosim_handle *h, cosim_chunk *c, double t) {
  int n = h->pb.n;
  long row = c->n_rows++;
  c->t[row] = t;
  memcpy(c->y + (size_t)row * n, N_VGetArrayPointer(h->yy), sizeof(double) * (size_t)n);
  memcpy(c->yp + (size_t)row * n, N_VGetArrayPointer(h->yp), sizeof(double) * (size_t)n);
  if (h->pb.n_modes > 0)
    memcpy(c->mode + (size_t)row * h->pb.n_modes, h->mode, sizeof(int) * (size_t)h->pb.n_modes);
}

/* the state IDA returned, where a recovery may go back to */
static void checkpoint(cosim_handle *h) {
  memcpy(h->ck_y, N_VGetArrayPointer(h->yy), sizeof(double) * (size_t)h->pb.n);
  memcpy(h->ck_yp, N_VGetArrayPointer(h->yp), sizeof(double) * (size_t)h->pb.n);
}

/* IDA's stop time: t_end, the next time event, or a block's next scheduled event after t_before */
static double next_stop(const cosim_handle *h, double t_before) {
  const cosim_problem *pb = &h->pb;
  double tstop = pb->t_end;
  int b;
  if (h->te_next < pb->n_time_events && pb->te_time[h->te_next] < tstop) tstop = pb->te_time[h->te_next];
  for (b = 0; b < pb->n_blocks; b++)   /* blocks' scheduled events (an FMU's time events) */
    if (pb->blocks[b]->next_time) {
      double tb = pb->blocks[b]->next_time(pb->blocks[b]->self, t_before);
      if (tb > t_before && tb < tstop) tstop = tb;
    }
  return tstop;
}

/* A recovery restart after IDASolve failed at *tret: 1 if IDA goes on (*tret: where), 0 if the
   restart failed too (*tret: the original failure's time). */
static int recover(cosim_handle *h, double t_before, sunrealtype *tret) {
  /* yy, yp hold IDA's last successful step at tret: a consistent restart there (as after an
     event) often passes what the corrector could not (a contact breaking away) */
  double t_failed = *tret;
  int ok;
  h->t_recovered = *tret;
  ok = cosim_reinit(h, *tret) >= 0;
  if (!ok && h->pb.n_blocks == 0 && t_before < *tret) {
    /* no consistent state at the last step (IDA can accept a step whose algebraic variables are far
       from converged: its first-iteration test uses an old rate estimate): go back to the state IDA
       last returned, before which nothing was stored or applied (no events since), and restart there */
    memcpy(N_VGetArrayPointer(h->yy), h->ck_y, sizeof(double) * (size_t)h->pb.n);
    memcpy(N_VGetArrayPointer(h->yp), h->ck_yp, sizeof(double) * (size_t)h->pb.n);
    *tret = t_before;
    h->st.t = *tret;
    ok = cosim_reinit(h, *tret) >= 0;
  }
  if (ok) {
    if (h->st.recoveries == 0) h->st.recovery_time = t_failed;
    h->st.recoveries++;
    h->st.message[0] = 0;
    return 1;
  }
  /* the restart failed too: report the original failure */
  *tret = t_failed;
  h->st.t = *tret;
  return 0;
}

/* IDASolve failed: the failing variable and block into the statistics */
static int solve_failed(cosim_handle *h, int flag, sunrealtype tret) {
  sunrealtype tc = tret;
  IDAGetCurrentTime(h->mem, &tc);
  h->st.fail_var = failing_variable(h);
  if (!h->st.message[0]) snprintf(h->st.message, sizeof(h->st.message), "IDASolve failed (%d)", flag);
  if (h->st.fail_block >= 0) {
    const char *bm = block_message(h->pb.blocks[h->st.fail_block]);
    char sm[512];
    memcpy(sm, h->st.message, sizeof(sm));
    sm[sizeof(sm) - 1] = 0;
    snprintf(h->st.message, sizeof(h->st.message), "external block %d failed: %.200s%s%.200s",
             h->st.fail_block, bm, bm[0] ? "; " : "", sm);
  }
  add_counters(h);
  h->st.n_done = h->k;
  return fail(h, flag, tc, NULL);
}

/* the blocks' scheduled events reached at tret (each applies its block's last indicator's action);
   quiet_only: only the communication points of sampled blocks (quiet_next_time); returns how many acted */
static int block_time_events(cosim_handle *h, double t_before, const cosim_event_point *at, int *stop,
                             int quiet_only) {
  const cosim_problem *pb = &h->pb;
  int b, off = h->n_gen_events, n = 0;
  for (b = 0; b < pb->n_blocks && !*stop; b++) {
    const cosim_block *B = pb->blocks[b];
    if (B->next_time && B->n_ev > 0 && (!quiet_only || B->quiet_next_time)) {
      double tb = B->next_time(B->self, t_before);
      if (tb > t_before && tb <= at->t) {
        int id = off + B->n_ev - 1, c;
        c = cosim_event_act(&h->ev, id, pb->ev_action[id], at, stop);
        h->ev.time_events++;
        n++;
        if (c >= 0 && *stop != COSIM_EVENT_LOG_FULL && !B->quiet_next_time)
          cosim_event_log(&h->ev, id, 0, at->t, c);
      }
    }
    off += B->n_ev;
  }
  return n;
}

/* IDA stopped on a scheduled time: the time events due and the blocks' */
static void at_stop_time(cosim_handle *h, double t_before, sunrealtype tret, int *stop) {
  cosim_event_point at = here(h, tret);
  cosim_time_events_handle(&h->ev, &h->te_next, tret, INFINITY, &at, 1, stop);
  block_time_events(h, t_before, &at, stop, 0);
}

/* IDA reached t_end: a sampled block's communication point there still acts (the last row shows the
   step that ends at t_end); no other scheduled event does, as in the simulator. 1 if one acted. */
static int at_end_points(cosim_handle *h, double t_before, sunrealtype tret, int *stop) {
  int b, due = 0;
  cosim_event_point at;
  for (b = 0; b < h->pb.n_blocks; b++) {
    const cosim_block *B = h->pb.blocks[b];
    if (B->quiet_next_time && B->next_time && B->n_ev > 0) {
      double tb = B->next_time(B->self, t_before);
      due |= tb > t_before && tb <= tret;
    }
  }
  if (!due) return 0;
  at = here(h, tret);
  return block_time_events(h, t_before, &at, stop, 1) > 0;
}

static int at_roots(cosim_handle *h, sunrealtype tret, int *stop) {
  cosim_event_point at = here(h, tret);
  IDAGetRootInfo(h->mem, h->rootsfound);
  return cosim_roots_handle(&h->ev, h->rootsfound, &at, stop);
}

/* after an event: the restart, and the output row if the event sits on it */
static int after_event(cosim_handle *h, cosim_chunk *c, int changed, double tout, sunrealtype tret) {
  double tdist;
  if (changed && cosim_reinit(h, tret) < 0) {
    h->st.n_done = h->k;
    return fail(h, COSIM_INIT_FAILED, tret, "consistent initialisation failed");
  }
  /* A stop located (to round-off) at the requested output time: asking IDASolve for the
     same tout again would return the same root forever (no re-init) or be refused as too
     close (after IDAReInit); the current state is stored as row k. */
  tdist = fabs(tout - tret);
  if (tdist == 0.0 || tdist < 2.0 * DBL_EPSILON * (fabs(tret) + fabs(tout))) {
    store(h, c, tout);
    h->k++;
  }
  return COSIM_RUNNING;
}

/* a block ended the run at its event at tret: the consistent state there is the last row, and the
   run is complete (its message says which block and why) */
static int terminated(cosim_handle *h, cosim_chunk *c, int changed, sunrealtype tret) {
  const cosim_block *B = h->pb.blocks[h->term_block];
  if (changed && cosim_reinit(h, tret) < 0) {
    h->st.n_done = h->k;
    return fail(h, COSIM_INIT_FAILED, tret, "consistent initialisation failed");
  }
  store(h, c, tret);
  h->k = h->pb.n_out;
  add_counters(h);
  h->st.n_done = h->k;
  h->finished = 1;
  h->st.status = COSIM_FINISHED;
  snprintf(h->st.message, sizeof(h->st.message), "terminated at t = %.9g s by external block %d: %.400s",
           (double)tret, h->term_block, block_message(B));
  return COSIM_FINISHED;
}

/* one IDASolve towards output row k: COSIM_RUNNING to go on, or the stop status */
static int advance_step(cosim_handle *h, cosim_chunk *c) {
  const cosim_problem *pb = &h->pb;
  double tout = t_row(h, h->k), t_before = h->st.t, tstop;
  sunrealtype tret = h->st.t;
  int flag, stop = 0, changed = 0, at_event = 0;
  checkpoint(h);
  tstop = next_stop(h, t_before);
  IDASetStopTime(h->mem, tstop);
  flag = IDASolve(h->mem, tout, &tret, h->yy, h->yp, IDA_NORMAL);
  IDAClearStopTime(h->mem);
  h->st.t = tret;
  if ((flag == IDA_CONV_FAIL || flag == IDA_ERR_FAIL) && h->st.recoveries < pb->max_recoveries &&
      tret > h->t_recovered) {
    if (recover(h, t_before, &tret)) return COSIM_RUNNING;
    flag = IDA_CONV_FAIL;
  }
  if (flag < 0) return solve_failed(h, flag, tret);
  if (flag == IDA_ROOT_RETURN) {
    changed = at_roots(h, tret, &stop);
    at_event = 1;
  } else if (flag == IDA_TSTOP_RETURN && tret == tstop && tstop < pb->t_end) {
    at_stop_time(h, t_before, tret, &stop);
    changed = 1;  /* a scheduled time is a restart: the forcing may have a kink there */
    at_event = 1;
  } else if (flag == IDA_TSTOP_RETURN && tret == tstop && tstop == pb->t_end && pb->n_blocks) {
    changed = at_event = at_end_points(h, t_before, tret, &stop);
  }
  if (stop) {
    add_counters(h);
    h->st.n_done = h->k;
    return fail(h, stop, tret, NULL);
  }
  if (h->term_block >= 0) return terminated(h, c, changed, tret);
  if (at_event) return after_event(h, c, changed, tout, tret);
  store(h, c, tout);
  h->k++;
  return COSIM_RUNNING;
}

/* Advance until out->max_rows output rows are stored, the event buffer (out->max_ev, at least
   n_events + n_time_events + 1 entries) may overflow, t_end is reached or the run stops.
   Returns COSIM_RUNNING, COSIM_FINISHED or a stop status (st.status). */
int cosim_advance(cosim_handle *h, cosim_chunk *out) {
  const cosim_problem *pb = &h->pb;
  out->n_rows = 0;
  out->n_ev = 0;
  if (h->finished) return h->st.status;
  if (!h->started) { snprintf(h->st.message, sizeof(h->st.message), "cosim_start not called");
                     return fail(h, COSIM_BAD_INPUT, pb->t0, NULL); }
  h->chunk = out;
  if (h->k == 0) {
    store(h, out, pb->t0);
    h->k = 1;
  }
  while (h->k < pb->n_out && out->n_rows < out->max_rows &&
         out->n_ev + pb->n_events + pb->n_time_events + 1 <= out->max_ev) {
    int status = advance_step(h, out);
    if (status != COSIM_RUNNING) return status;
  }
  h->st.n_done = h->k;
  if (h->k >= pb->n_out) {
    add_counters(h);
    h->finished = 1;
    h->st.status = COSIM_FINISHED;
    h->st.message[0] = 0;
    return COSIM_FINISHED;
  }
  return COSIM_RUNNING;
}

void cosim_get_state(cosim_handle *h, double *t, double *y, double *yp, int *mode) {
  *t = h->st.t;
  memcpy(y, N_VGetArrayPointer(h->yy), sizeof(double) * (size_t)h->pb.n);
  memcpy(yp, N_VGetArrayPointer(h->yp), sizeof(double) * (size_t)h->pb.n);
  if (h->pb.n_modes > 0) memcpy(mode, h->mode, sizeof(int) * (size_t)h->pb.n_modes);
}

/* outputs on stored rows (each with its own modes); want[k] != 0 selects output k */
void cosim_outputs_rows(cosim_handle *h, int nt, const double *t, const double *y,
                        const double *yp, const int *modes, const int *want, double *out) {
  int i, n = h->pb.n, nm = h->pb.n_modes, no = h->pb.n_outputs;
  cosim_ctx c = h->ctx;
  for (i = 0; i < nt; i++) {
    c.mode = nm > 0 ? modes + (size_t)i * nm : h->mode;
    cosim_outputs(&c, t[i], y + (size_t)i * n, yp + (size_t)i * n, want, out + (size_t)i * no);
  }
}

/* residual and Jacobian values at a point (tests and the reference backend's blocks) */
int cosim_eval_residual(cosim_handle *h, double t, const double *y, const double *yp, double *res) {
  return model_residual(h, t, y, yp, res);
}

int cosim_eval_jacobian(cosim_handle *h, double t, const double *y, const double *yp, double cj,
                        double *jv) {
  if (model_jacobian(h, t, y, yp, cj) != 0) return -1;
  memcpy(jv, h->jv, sizeof(double) * (size_t)h->pb.nnz);
  return 0;
}

int cosim_eval_events(cosim_handle *h, double t, const double *y, const double *yp, double *g) {
  return model_events(h, t, y, yp, g);
}

int cosim_driver_abi_version(void) { return COSIM_ABI_VERSION; }
int cosim_sizeof_problem(void) { return (int)sizeof(cosim_problem); }
int cosim_sizeof_stats(void) { return (int)sizeof(cosim_stats); }
int cosim_sizeof_elements(void) { return (int)sizeof(cosim_elements); }
int cosim_sizeof_chunk(void) { return (int)sizeof(cosim_chunk); }
int cosim_sizeof_block(void) { return (int)sizeof(cosim_block); }
int cosim_status_code(const char *name) {
  static const struct { const char *name; int code; } codes[] = {
      {"RUNNING", COSIM_RUNNING}, {"FINISHED", COSIM_FINISHED}, {"CHATTER", COSIM_CHATTER},
      {"EVENT_LOG_FULL", COSIM_EVENT_LOG_FULL}, {"BLOCK_FAILED", COSIM_BLOCK_FAILED},
      {"BAD_INPUT", COSIM_BAD_INPUT}, {"NO_MEMORY", COSIM_NO_MEMORY},
      {"INIT_FAILED", COSIM_INIT_FAILED}};
  size_t i;
  for (i = 0; i < sizeof(codes) / sizeof(codes[0]); i++)
    if (strcmp(codes[i].name, name) == 0) return codes[i].code;
  return -1000;
}
