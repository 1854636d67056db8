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
 * transitions, state resets, external-block updates); at a stop on a time event its actions
 * are applied. After any change, and at every time event, IDA is re-initialised consistently
 * (IDAReInit + IDACalcIC(IDA_YA_YDP_INIT)). The Python reference (cosim/solver/reference.py)
 * makes the same calls in the same order.
 *
 * The generated model (cosim_model.h) is linked in; external blocks are reached through
 * function pointers. The scikit-sundae wheel ships no SUNDIALS headers, so every SUNDIALS
 * type and function used is declared here by hand (SUNDIALS 7.x, double precision, 32-bit
 * sunindextype, no MPI).
 *
 * Compile: gcc -O2 -fPIC -shared -ffp-contract=off -std=c99 ...
 */
#include <math.h>
#include <float.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cosim_model.h"

#include "sundials_decls.h"
#include "block_solver.h"
#include "dense_solver.h"

/* ------------------------------------------------------------------ */
/* Problem and statistics (mirrored by ctypes in cosim/native_backend) */
/* ------------------------------------------------------------------ */
typedef struct {
  int n, n_events, n_modes, n_outputs, n_params, n_out;
  double rtol, t0, dt, t_end, first_step, min_step, max_step, calc_init_dt;
  int max_order, max_nonlin_iters, max_conv_fails;
  long max_num_steps;
  const double *atol, *id;
  /* linear solver: 0 dense, 1 band (mu, ml), 2 sparse (SuperLU_MT, ordering), 3 bordered
     block-triangular (bplan; block_solver.c) */
  int linsol, mu, ml, ordering, nthreads, nnz;
  const int *colptr, *rowidx;      /* CSC pattern of dF/dz + cj dF/dz' */
  /* events: root events 0..n_events-1 (generated ones, then the blocks'), then time events */
  const int *ev_direction, *ev_action;
  int n_time_events;
  const double *te_time;
  const int *te_action;
  /* actions (one per event, shared table) */
  const int *act_slot, *act_trans_start, *act_trans_count, *trans_from, *trans_to;
  const int *act_reset, *act_block;
  double chatter_window;
  int chatter_warn, chatter_max, max_events;
  /* model context */
  const double *p, *nominal, *row_nominal;
  int n_kinds;
  const cosim_elements *elements;
  int n_blocks;
  cosim_block *const *blocks;
  const int *block_jac;            /* per block n_rows*n_dep Jacobian slots, concatenated */
  /* chatter guard: the group each action counts in (-1: none), n_chatter groups */
  const int *act_chatter;
  int n_chatter;
  const cosim_blockplan *bplan;    /* linsol 3 only */
  /* recovery restarts: after a convergence or error-test failure at a later time than the last
     one, re-initialise consistently at IDA's last step and go on, at most max_recoveries times */
  int max_recoveries;
} cosim_problem;

typedef struct {
  long steps, res_evals, jac_evals, lin_res_evals, nonlin_iters,
      nonlin_conv_fails, err_test_fails, root_evals;
  long reinits, n_events, spurious_roots, time_events, recoveries, ic_retries;
  int status, fail_var, fail_event, warn_event, fail_block;
  long n_done;
  double t_fail, warn_time, t, recovery_time;   /* recovery_time: the first recovery (NaN: none) */
  char message[512];
} cosim_stats;

typedef struct cosim_handle {
  cosim_problem pb;
  cosim_ctx ctx;
  cosim_stats st;
  SUNContext sctx;
  N_Vector yy, yp, atol, idv, ele, ewt;
  SUNMatrix A;
  SUNLinearSolver LS;
  void *mem;
  double *p, *nominal, *row_nominal, *jv, *bx, *bxp, *br, *bJ, *bg;
  int *mode, *rootsfound, *chat_count, *chat_head, *block_jac_off;
  double *chat_times;
  int chat_cap, n_gen_events, bmax_rows, bmax_dep;
  int counted;   /* the current IDA segment's counters are in st already */
  long k;        /* next output row */
  int te_next;   /* next time event */
  int started, finished;
  double t_recovered;   /* time of the last recovery restart (or t0) */
  double *ck_y, *ck_yp; /* the state IDA last returned (an output row, an event, a restart): a recovery
                           that cannot re-initialise at the failed step's start goes back there */
} cosim_handle;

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

/* the chatter guard; returns nonzero to stop */
/* counts one more event of chatter group `slot` (a mode slot, or a component's logged events) */
static int chatter(cosim_handle *h, int slot, int ev, double t) {
  const cosim_problem *pb = &h->pb;
  double *ts = h->chat_times + (size_t)slot * h->chat_cap;
  int c, cnt = 0;
  ts[h->chat_head[slot]] = t;
  h->chat_head[slot] = (h->chat_head[slot] + 1) % h->chat_cap;
  if (h->chat_count[slot] < h->chat_cap) h->chat_count[slot]++;
  for (c = 0; c < h->chat_count[slot]; c++)
    if (t - ts[c] <= pb->chatter_window) cnt++;
  if (pb->chatter_warn > 0 && cnt > pb->chatter_warn && h->st.warn_event < 0) {
    h->st.warn_event = ev;
    h->st.warn_time = t;
  }
  if (pb->chatter_max > 0 && cnt > pb->chatter_max) {
    snprintf(h->st.message, sizeof(h->st.message),
             "chattering: chatter group %d fired %d times within %g s (event %d, t=%.17g)", slot,
             cnt, pb->chatter_window, ev, t);
    h->st.fail_event = ev;
    return 1;
  }
  return 0;
}

/* Apply event ev (its action); returns 1 if the state or a mode changed, 0 if not, -1 if
   ignored as spurious (not logged), or a negative status - 10 on a stop. */
static int apply_event(cosim_handle *h, int ev, int action, double t, int *stop) {
  const cosim_problem *pb = &h->pb;
  int slot = pb->act_slot[action], changed = 0, j;
  double *y = N_VGetArrayPointer(h->yy), *yp = N_VGetArrayPointer(h->yp);
  if (slot >= 0) {
    int found = -1;
    for (j = pb->act_trans_start[action];
         j < pb->act_trans_start[action] + pb->act_trans_count[action]; j++)
      if (pb->trans_from[j] == h->mode[slot]) { found = j; break; }
    if (found < 0) return -1;
    h->mode[slot] = pb->trans_to[found];
    changed = 1;
  }
  if (pb->act_reset[action] >= 0) {
    cosim_reset(&h->ctx, pb->act_reset[action], t, y, yp);
    changed = 1;
  }
  if (pb->act_block[action] >= 0) {
    int b = pb->act_block[action], d, bchanged = 0;
    const cosim_block *B = pb->blocks[b];
    gather(h, B, y, yp);
    if (B->event_update(B->self, t, h->bx, &bchanged) != 0) {
      h->st.fail_block = b;
      snprintf(h->st.message, sizeof(h->st.message), "external block %d: event update failed: %.400s", b,
               block_message(B));
      *stop = COSIM_BLOCK_FAILED;
      return changed;
    }
    if (bchanged) {
      for (d = 0; d < B->n_dep; d++) y[B->dep[d]] = h->bx[d] / h->nominal[B->dep[d]];
      changed = 1;
    }
  }
  if (h->st.n_events >= pb->max_events) {
    snprintf(h->st.message, sizeof(h->st.message), "event log full (max_events=%d) at t=%.17g (event %d)",
             pb->max_events, t, ev);
    h->st.fail_event = ev;
    *stop = COSIM_EVENT_LOG_FULL;
    return changed;
  }
  if (pb->act_chatter[action] >= 0 && chatter(h, pb->act_chatter[action], ev, t)) *stop = COSIM_CHATTER;
  return changed;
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

static int reinit(cosim_handle *h, double t) {
  add_counters(h);
  h->st.reinits++;
  return consistent_ic(h, t);
}

/* ------------------------------------------------------------------ */
/* Entry points                                                        */
/* ------------------------------------------------------------------ */
void cosim_free(cosim_handle *h) {
  if (!h) return;
  if (h->mem) IDAFree(&h->mem);
  if (h->LS) SUNLinSolFree(h->LS);
  if (h->A) SUNMatDestroy(h->A);
  if (h->yy) N_VDestroy(h->yy);
  if (h->yp) N_VDestroy(h->yp);
  if (h->atol) N_VDestroy(h->atol);
  if (h->idv) N_VDestroy(h->idv);
  if (h->ele) N_VDestroy(h->ele);
  if (h->ewt) N_VDestroy(h->ewt);
  free(h->p); free(h->nominal); free(h->row_nominal); free(h->jv);
  free(h->bx); free(h->bxp); free(h->br); free(h->bJ); free(h->bg);
  free(h->mode); free(h->rootsfound); free(h->chat_count); free(h->chat_head);
  free(h->chat_times); free(h->block_jac_off); free(h->ck_y); free(h->ck_yp);
  if (h->sctx) SUNContext_Free(&h->sctx);
  free(h);
}

#define NEED(ptr)                                                            \
  do {                                                                       \
    if (!(ptr)) {                                                            \
      snprintf(st->message, sizeof(st->message), "memory allocation failed"); \
      st->status = COSIM_NO_MEMORY;                                          \
      cosim_free(h);                                                         \
      return NULL;                                                           \
    }                                                                        \
  } while (0)

/* Creates the IDA instance; the problem's arrays must outlive the handle, except p, nominal
   and row_nominal, which are copied (cosim_set_params replaces them). */
cosim_handle *cosim_create(const cosim_problem *pb, cosim_stats *st) {
  cosim_handle *h;
  int n = pb->n, b, flag, nev = pb->n_events > 0 ? pb->n_events : 1;
  memset(st, 0, sizeof(*st));
  if (n <= 0 || pb->n_out < 1 || pb->n_events < 0 || pb->n_modes < 0 || pb->nnz < 0 ||
      pb->linsol < 0 || pb->linsol > 3 || pb->n_blocks < 0) {
    snprintf(st->message, sizeof(st->message), "invalid problem dimensions");
    st->status = COSIM_BAD_INPUT;
    return NULL;
  }
  h = (cosim_handle *)calloc(1, sizeof(cosim_handle));
  if (!h) { st->status = COSIM_NO_MEMORY; return NULL; }
  h->pb = *pb;
  h->st.fail_var = h->st.fail_event = h->st.warn_event = h->st.fail_block = -1;
  h->st.t_fail = h->st.warn_time = NAN;
  NEED(h->p = (double *)calloc((size_t)(pb->n_params > 0 ? pb->n_params : 1), sizeof(double)));
  NEED(h->nominal = (double *)malloc(sizeof(double) * (size_t)n));
  NEED(h->row_nominal = (double *)malloc(sizeof(double) * (size_t)n));
  NEED(h->jv = (double *)calloc((size_t)(pb->nnz > 0 ? pb->nnz : 1), sizeof(double)));
  NEED(h->mode = (int *)calloc((size_t)(pb->n_modes > 0 ? pb->n_modes : 1), sizeof(int)));
  NEED(h->rootsfound = (int *)calloc((size_t)nev, sizeof(int)));
  if (pb->n_params > 0) memcpy(h->p, pb->p, sizeof(double) * (size_t)pb->n_params);
  memcpy(h->nominal, pb->nominal, sizeof(double) * (size_t)n);
  memcpy(h->row_nominal, pb->row_nominal, sizeof(double) * (size_t)n);
  h->chat_cap = (pb->chatter_max > pb->chatter_warn ? pb->chatter_max : pb->chatter_warn) + 1;
  if (h->chat_cap < 1) h->chat_cap = 1;
  NEED(h->chat_count = (int *)calloc((size_t)(pb->n_chatter > 0 ? pb->n_chatter : 1), sizeof(int)));
  NEED(h->chat_head = (int *)calloc((size_t)(pb->n_chatter > 0 ? pb->n_chatter : 1), sizeof(int)));
  NEED(h->chat_times = (double *)calloc((size_t)(pb->n_chatter > 0 ? pb->n_chatter : 1) * h->chat_cap,
                                        sizeof(double)));
  h->n_gen_events = pb->n_events;
  NEED(h->block_jac_off = (int *)calloc((size_t)(pb->n_blocks > 0 ? pb->n_blocks : 1), sizeof(int)));
  h->bmax_rows = h->bmax_dep = 1;
  for (b = 0; b < pb->n_blocks; b++) {
    const cosim_block *B = pb->blocks[b];
    if (!B || !B->residual || B->n_rows < 0 || B->n_dep < 0 || (B->n_ev > 0 && !B->events)) {
      snprintf(st->message, sizeof(st->message), "invalid external block %d", b);
      st->status = COSIM_BAD_INPUT;
      cosim_free(h);
      return NULL;
    }
    h->n_gen_events -= B->n_ev;
    if (b + 1 < pb->n_blocks) h->block_jac_off[b + 1] = h->block_jac_off[b] + B->n_rows * B->n_dep;
    if (B->n_rows > h->bmax_rows) h->bmax_rows = B->n_rows;
    if (B->n_dep > h->bmax_dep) h->bmax_dep = B->n_dep;
  }
  NEED(h->ck_y = (double *)malloc(sizeof(double) * (size_t)(n > 0 ? n : 1)));
  NEED(h->ck_yp = (double *)malloc(sizeof(double) * (size_t)(n > 0 ? n : 1)));
  NEED(h->bx = (double *)malloc(sizeof(double) * (size_t)h->bmax_dep));
  NEED(h->bxp = (double *)malloc(sizeof(double) * (size_t)h->bmax_dep));
  NEED(h->br = (double *)malloc(sizeof(double) * (size_t)h->bmax_rows));
  NEED(h->bJ = (double *)malloc(sizeof(double) * (size_t)h->bmax_rows * h->bmax_dep));
  h->ctx.p = h->p;
  h->ctx.mode = h->mode;
  h->ctx.nominal = h->nominal;
  h->ctx.row_nominal = h->row_nominal;
  h->ctx.elements = pb->elements;
  h->ctx.n_kinds = pb->n_kinds;
  h->ctx.n = pb->n;

  if (SUNContext_Create(SUN_COMM_NULL, &h->sctx) != 0 || !h->sctx) NEED(NULL);
  SUNContext_ClearErrHandlers(h->sctx);
  SUNContext_PushErrHandler(h->sctx, err_handler, (void *)&h->st);
  NEED(h->yy = N_VNew_Serial(n, h->sctx));
  NEED(h->yp = N_VNew_Serial(n, h->sctx));
  NEED(h->atol = N_VNew_Serial(n, h->sctx));
  NEED(h->idv = N_VNew_Serial(n, h->sctx));
  NEED(h->ele = N_VNew_Serial(n, h->sctx));
  NEED(h->ewt = N_VNew_Serial(n, h->sctx));
  memcpy(N_VGetArrayPointer(h->atol), pb->atol, sizeof(double) * (size_t)n);
  memcpy(N_VGetArrayPointer(h->idv), pb->id, sizeof(double) * (size_t)n);
  if (pb->linsol == 1) {
    NEED(h->A = SUNBandMatrix(n, pb->mu, pb->ml, h->sctx));
    NEED(h->LS = SUNLinSol_Band(h->yy, h->A, h->sctx));
  } else if (pb->linsol == 3) {
    if (!pb->bplan || pb->bplan->n != n) {
      snprintf(st->message, sizeof(st->message), "block solver: no plan for %d unknowns", n);
      st->status = COSIM_BAD_INPUT;
      cosim_free(h);
      return NULL;
    }
    NEED(h->A = SUNSparseMatrix(n, n, pb->nnz > 0 ? pb->nnz : 1, CSC_MAT, h->sctx));
    {
      sunindextype *cp = SUNSparseMatrix_IndexPointers(h->A), *ri = SUNSparseMatrix_IndexValues(h->A);
      int j;
      for (j = 0; j <= n; j++) cp[j] = pb->colptr[j];
      for (j = 0; j < pb->nnz; j++) ri[j] = pb->rowidx[j];
    }
    NEED(h->LS = cosim_block_solver(pb->bplan, h->sctx));
  } else if (pb->linsol == 2) {
    NEED(h->A = SUNSparseMatrix(n, n, pb->nnz > 0 ? pb->nnz : 1, CSC_MAT, h->sctx));
    NEED(h->LS = SUNLinSol_SuperLUMT(h->yy, h->A, pb->nthreads > 0 ? pb->nthreads : 1, h->sctx));
    SUNLinSol_SuperLUMTSetOrdering(h->LS, pb->ordering);
  } else {
    NEED(h->A = SUNDenseMatrix(n, n, h->sctx));
    /* SUNDIALS' own LU, solved over its nonzeros (dense_solver.h); its dense solver if this build's
       operations table could not be located */
    h->LS = cosim_dense_solver(n, h->sctx);
    if (!h->LS) NEED(h->LS = SUNLinSol_Dense(h->yy, h->A, h->sctx));
  }
  NEED(h->mem = IDACreate(h->sctx));
  memcpy(st, &h->st, sizeof(*st));
  (void)flag;
  return h;
}
#undef NEED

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
}

/* new parameter values (same structure); takes effect at once: call cosim_start to restart */
int cosim_set_params(cosim_handle *h, const double *p, const double *nominal,
                     const double *row_nominal) {
  if (h->pb.n_params > 0) memcpy(h->p, p, sizeof(double) * (size_t)h->pb.n_params);
  memcpy(h->nominal, nominal, sizeof(double) * (size_t)h->pb.n);
  memcpy(h->row_nominal, row_nominal, sizeof(double) * (size_t)h->pb.n);
  return 0;
}

/* (Re)start at t0 from y0, yp0, mode0: setup on first call, IDAReInit afterwards, then the
   time events at or before t0 and IDACalcIC. Counters and the event log restart. */
int cosim_start(cosim_handle *h, const double *y0, const double *yp0, const int *mode0) {
  const cosim_problem *pb = &h->pb;
  int flag, n = pb->n;
  memset(&h->st, 0, sizeof(h->st));
  h->st.fail_var = h->st.fail_event = h->st.warn_event = h->st.fail_block = -1;
  h->st.t_fail = h->st.warn_time = h->st.recovery_time = NAN;
  h->t_recovered = pb->t0;   /* a failure at the start itself is not recovered (no progress) */
  memset(h->chat_count, 0, sizeof(int) * (size_t)(pb->n_chatter > 0 ? pb->n_chatter : 1));
  memset(h->chat_head, 0, sizeof(int) * (size_t)(pb->n_chatter > 0 ? pb->n_chatter : 1));
  h->k = 0;
  h->te_next = 0;
  h->finished = 0;
  memcpy(N_VGetArrayPointer(h->yy), y0, sizeof(double) * (size_t)n);
  memcpy(N_VGetArrayPointer(h->yp), yp0, sizeof(double) * (size_t)n);
  if (pb->n_modes > 0) memcpy(h->mode, mode0, sizeof(int) * (size_t)pb->n_modes);
  {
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
  }
  /* time events at or before t0 act on the initial state */
  while (h->te_next < pb->n_time_events && pb->te_time[h->te_next] <= pb->t0) {
    int stop = 0;
    apply_event(h, pb->n_events + h->te_next, pb->te_action[h->te_next], pb->t0, &stop);
    h->te_next++;
  }
  if (!h->started) {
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
    CHECK(IDASetMaxNonlinIters(h->mem, pb->max_nonlin_iters));
    CHECK(IDASetMaxConvFails(h->mem, pb->max_conv_fails));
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
  }
  h->counted = 0;
  flag = consistent_ic(h, pb->t0);
  if (flag < 0) return fail(h, COSIM_INIT_FAILED, pb->t0, "consistent initialisation failed");
  h->st.t = pb->t0;
  return 0;
}

static void store(cosim_handle *h, long row, double *t_rows, double *y_rows, double *yp_rows,
                  int *mode_rows, double t) {
  int n = h->pb.n;
  t_rows[row] = t;
  memcpy(y_rows + (size_t)row * n, N_VGetArrayPointer(h->yy), sizeof(double) * (size_t)n);
  memcpy(yp_rows + (size_t)row * n, N_VGetArrayPointer(h->yp), sizeof(double) * (size_t)n);
  if (h->pb.n_modes > 0)
    memcpy(mode_rows + (size_t)row * h->pb.n_modes, h->mode, sizeof(int) * (size_t)h->pb.n_modes);
}

static int log_event(cosim_handle *h, int ev, int dir, double t, int max_ev, double *ev_t,
                     int *ev_i, int *ev_d, int *n_ev) {
  ev_t[*n_ev] = t;
  ev_i[*n_ev] = ev;
  ev_d[*n_ev] = dir;
  (*n_ev)++;
  h->st.n_events++;
  return *n_ev >= max_ev;
}

/* Advance until max_rows output rows are stored, the event buffer (max_ev, at least
   n_events + n_time_events + 1 entries) may overflow, t_end is reached or the run stops.
   Returns COSIM_RUNNING, COSIM_FINISHED or a stop status (st.status). */
int cosim_advance(cosim_handle *h, int max_rows, double *t_rows, double *y_rows,
                  double *yp_rows, int *mode_rows, int *n_rows, int max_ev, double *ev_t,
                  int *ev_i, int *ev_d, int *n_ev) {
  const cosim_problem *pb = &h->pb;
  int flag, i;
  sunrealtype tret = h->st.t;
  *n_rows = 0;
  *n_ev = 0;
  if (h->finished) return h->st.status;
  if (!h->started) { snprintf(h->st.message, sizeof(h->st.message), "cosim_start not called");
                     return fail(h, COSIM_BAD_INPUT, pb->t0, NULL); }
  if (h->k == 0) {
    store(h, (*n_rows)++, t_rows, y_rows, yp_rows, mode_rows, pb->t0);
    h->k = 1;
  }
  while (h->k < pb->n_out && *n_rows < max_rows &&
         *n_ev + pb->n_events + pb->n_time_events + 1 <= max_ev) {
    double tout = t_row(h, h->k);
    double tstop = pb->t_end;
    int changed = 0, stop = 0, at_time_event = 0, b;
    double t_before = h->st.t;
    memcpy(h->ck_y, N_VGetArrayPointer(h->yy), sizeof(double) * (size_t)pb->n);
    memcpy(h->ck_yp, N_VGetArrayPointer(h->yp), sizeof(double) * (size_t)pb->n);
    if (h->te_next < pb->n_time_events && pb->te_time[h->te_next] < tstop)
      tstop = pb->te_time[h->te_next];
    for (b = 0; b < pb->n_blocks; b++)   /* blocks' scheduled events (an FMU's time events) */
      if (pb->blocks[b]->next_time) {
        double tb = pb->blocks[b]->next_time(pb->blocks[b]->self, t_before);
        if (tb > t_before && tb < tstop) tstop = tb;
      }
    IDASetStopTime(h->mem, tstop);
    flag = IDASolve(h->mem, tout, &tret, h->yy, h->yp, IDA_NORMAL);
    IDAClearStopTime(h->mem);
    h->st.t = tret;
    if ((flag == IDA_CONV_FAIL || flag == IDA_ERR_FAIL) && h->st.recoveries < pb->max_recoveries &&
        tret > h->t_recovered) {
      /* yy, yp hold IDA's last successful step at tret: a consistent restart there (as after an
         event) often passes what the corrector could not (a contact breaking away) */
      double t_failed = tret;
      int ok;
      h->t_recovered = tret;
      ok = reinit(h, tret) >= 0;
      if (!ok && pb->n_blocks == 0 && t_before < tret) {
        /* no consistent state at the last step (IDA can accept a step whose algebraic variables are far
           from converged: its first-iteration test uses an old rate estimate): go back to the state IDA
           last returned, before which nothing was stored or applied (no events since), and restart there */
        memcpy(N_VGetArrayPointer(h->yy), h->ck_y, sizeof(double) * (size_t)pb->n);
        memcpy(N_VGetArrayPointer(h->yp), h->ck_yp, sizeof(double) * (size_t)pb->n);
        tret = t_before;
        h->st.t = tret;
        ok = reinit(h, tret) >= 0;
      }
      if (ok) {
        if (h->st.recoveries == 0) h->st.recovery_time = t_failed;
        h->st.recoveries++;
        h->st.message[0] = 0;
        continue;
      }
      /* the restart failed too: report the original failure */
      tret = t_failed;
      h->st.t = tret;
      flag = IDA_CONV_FAIL;
    }
    if (flag < 0) {
      sunrealtype tc = tret;
      IDAGetCurrentTime(h->mem, &tc);
      h->st.fail_var = failing_variable(h);
      if (!h->st.message[0]) snprintf(h->st.message, sizeof(h->st.message), "IDASolve failed (%d)", flag);
      if (h->st.fail_block >= 0) {
        char sm[512];
        memcpy(sm, h->st.message, sizeof(sm));
        sm[sizeof(sm) - 1] = 0;
        snprintf(h->st.message, sizeof(h->st.message), "external block %d failed: %.200s%s%.200s",
                 h->st.fail_block, block_message(pb->blocks[h->st.fail_block]),
                 block_message(pb->blocks[h->st.fail_block])[0] ? "; " : "", sm);
      }
      add_counters(h);
      h->st.n_done = h->k;
      return fail(h, flag, tc, NULL);
    }
    if (flag == IDA_ROOT_RETURN) {
      IDAGetRootInfo(h->mem, h->rootsfound);
      for (i = 0; i < pb->n_events && !stop; i++) {
        int c;
        if (h->rootsfound[i] == 0) continue;
        c = apply_event(h, i, pb->ev_action[i], tret, &stop);
        if (c < 0) { h->st.spurious_roots++; continue; }
        if (stop == COSIM_EVENT_LOG_FULL) break;
        changed |= c;
        log_event(h, i, h->rootsfound[i], tret, max_ev, ev_t, ev_i, ev_d, n_ev);
      }
    } else if (flag == IDA_TSTOP_RETURN && tret == tstop && tstop < pb->t_end) {
      at_time_event = 1;
      while (h->te_next < pb->n_time_events && pb->te_time[h->te_next] <= tret && !stop) {
        int id = pb->n_events + h->te_next, c;
        c = apply_event(h, id, pb->te_action[h->te_next], tret, &stop);
        h->te_next++;
        h->st.time_events++;
        if (c < 0) { h->st.spurious_roots++; continue; }
        if (stop == COSIM_EVENT_LOG_FULL) break;
        log_event(h, id, 0, tret, max_ev, ev_t, ev_i, ev_d, n_ev);
      }
      {
        int off = h->n_gen_events;
        for (b = 0; b < pb->n_blocks && !stop; b++) {
          const cosim_block *B = pb->blocks[b];
          if (B->next_time && B->n_ev > 0) {
            double tb = B->next_time(B->self, t_before);
            if (tb > t_before && tb <= tret) {
              int id = off + B->n_ev - 1, c;
              c = apply_event(h, id, pb->ev_action[id], tret, &stop);
              h->st.time_events++;
              if (c >= 0 && stop != COSIM_EVENT_LOG_FULL && !B->quiet_next_time)
                log_event(h, id, 0, tret, max_ev, ev_t, ev_i, ev_d, n_ev);
            }
          }
          off += B->n_ev;
        }
      }
      changed = 1;  /* a scheduled time is a restart: the forcing may have a kink there */
    }
    if (stop) {
      add_counters(h);
      h->st.n_done = h->k;
      return fail(h, stop, tret, NULL);
    }
    if (flag == IDA_ROOT_RETURN || at_time_event) {
      if (changed) {
        flag = reinit(h, tret);
        if (flag < 0) {
          h->st.n_done = h->k;
          return fail(h, COSIM_INIT_FAILED, tret, "consistent initialisation failed");
        }
      }
      /* A stop located (to round-off) at the requested output time: asking IDASolve for the
         same tout again would return the same root forever (no re-init) or be refused as too
         close (after IDAReInit); the current state is stored as row k. */
      {
        double tdist = fabs(tout - tret);
        if (tdist == 0.0 || tdist < 2.0 * DBL_EPSILON * (fabs(tret) + fabs(tout))) {
          store(h, (*n_rows)++, t_rows, y_rows, yp_rows, mode_rows, tout);
          h->k++;
        }
      }
      continue;
    }
    store(h, (*n_rows)++, t_rows, y_rows, yp_rows, mode_rows, tout);
    h->k++;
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
