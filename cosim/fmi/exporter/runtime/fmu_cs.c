/*
 * fmu_cs.c -- Co-Simulation of an exported cosim FMU on the simulator's own IDA driver.
 *
 * ida_driver.c (cosim/solver/native) is linked into the FMU unchanged, with its event interpreter
 * and linear solvers: the FMU solves its DAE with the same calls, in the same order, as the native
 * backend (IDAReInit + IDACalcIC after every event, roots located by IDA inside each communication
 * step). A communication step is one output row of the driver: the handle's output grid is moved to
 * (t, t + h) before each step, so IDA keeps its history across steps and interpolates at t + h, as it
 * does at output times. The FMU's SUNDIALS libraries are the scikit-sundae wheel's, bundled next to
 * the binary.
 */
#include <limits.h>
#include <stdlib.h>
#include <string.h>

#include "ida_driver.h"
#include "fmu_model.h"

/* The exported FMU always takes the dense or band linear solver (small systems): SuperLU_MT and its
   BLAS are not bundled. These definitions satisfy the driver's references; they are never chosen. */
SUNLinearSolver SUNLinSol_SuperLUMT(N_Vector y, SUNMatrix A, int num_threads, SUNContext sunctx) {
  (void)y; (void)A; (void)num_threads; (void)sunctx;
  return NULL;
}

SUNErrCode SUNLinSol_SuperLUMTSetOrdering(SUNLinearSolver S, int ordering_choice) {
  (void)S; (void)ordering_choice;
  return -1;
}

typedef struct {
  cosim_handle *h;
  double trow[1];
  double *yrow, *yprow, *ev_t;
  int *mrow, *ev_i, *ev_d;
  int cap;
} cs_data;

void fmu_cs_free(fmu_inst *m) {
  cs_data *d = (cs_data *)m->cs;
  if (!d) return;
  if (d->h) cosim_free(d->h);
  free(d->yrow); free(d->yprow); free(d->ev_t); free(d->mrow); free(d->ev_i); free(d->ev_d);
  free(d);
  m->cs = NULL;
}

static int cs_fail(fmu_inst *m, const char *what) {
  cs_data *d = (cs_data *)m->cs;
  fmu_logf(m, FMU_ERROR, "logStatusError", "%s: %s", what, d && d->h ? d->h->st.message : "");
  return -1;
}

/* the step's buffers: one output row and an event log of cap entries */
static cs_data *cs_data_new(void) {
  cs_data *d = (cs_data *)calloc(1, sizeof(cs_data));
  if (!d) return NULL;
  d->cap = 4 * fmu_n_events + 8;
  d->yrow = (double *)calloc((size_t)fmu_n, sizeof(double));
  d->yprow = (double *)calloc((size_t)fmu_n, sizeof(double));
  d->mrow = (int *)calloc((size_t)(fmu_n_modes > 0 ? fmu_n_modes : 1), sizeof(int));
  d->ev_t = (double *)calloc((size_t)d->cap, sizeof(double));
  d->ev_i = (int *)calloc((size_t)d->cap, sizeof(int));
  d->ev_d = (int *)calloc((size_t)d->cap, sizeof(int));
  return d;
}

/* the driver's problem: sizes, tolerances and solver settings from the generated data */
static void problem_solver(fmu_inst *m, cosim_problem *pb) {
  pb->n = fmu_n;
  pb->n_events = fmu_n_events;
  pb->n_modes = fmu_n_modes;
  pb->n_outputs = fmu_n_outputs;
  pb->n_params = fmu_n_params;
  pb->n_out = INT_MAX;
  pb->rtol = fmu_rtol;
  pb->t0 = m->t;
  pb->dt = 1.0;
  pb->t_end = m->stop_defined ? m->t_stop : 1e300;
  pb->first_step = fmu_first_step;
  pb->min_step = fmu_min_step;
  pb->max_step = fmu_max_step;
  pb->calc_init_dt = fmu_calc_init_dt;
  pb->max_order = fmu_max_order;
  pb->max_nonlin_iters = fmu_max_nonlin_iters;
  pb->max_conv_fails = fmu_max_conv_fails;
  pb->max_num_steps = fmu_max_num_steps;
  pb->nonlin_conv_coef = fmu_nonlin_conv_coef;
  pb->newton_rate_floor = fmu_newton_rate_floor;
  pb->atol = m->cs_atol;
  pb->id = fmu_id;
  pb->linsol = fmu_linsol;
  pb->mu = fmu_mu;
  pb->ml = fmu_ml;
  pb->ordering = 3;
  pb->nthreads = 1;
  pb->nnz = fmu_nnz;
  pb->colptr = fmu_colptr;
  pb->rowidx = fmu_rowidx;
}

/* the driver's problem: the event table and the model context */
static void problem_events(fmu_inst *m, cosim_problem *pb) {
  pb->ev_direction = fmu_ev_direction;
  pb->ev_action = fmu_ev_action;
  pb->n_time_events = fmu_n_time_events;
  pb->te_time = fmu_te_time;
  pb->te_action = fmu_te_action;
  pb->act_slot = fmu_act_slot;
  pb->act_trans_start = fmu_act_trans_start;
  pb->act_trans_count = fmu_act_trans_count;
  pb->trans_from = fmu_trans_from;
  pb->trans_to = fmu_trans_to;
  pb->act_reset = fmu_act_reset;
  pb->act_block = fmu_act_block;
  pb->chatter_window = fmu_chatter_window;
  pb->chatter_warn = fmu_chatter_warn;
  pb->chatter_max = fmu_chatter_max;
  pb->max_events = INT_MAX - 1;
  pb->p = m->p;
  pb->nominal = fmu_nominal;
  pb->row_nominal = fmu_row_nominal;
  pb->act_chatter = fmu_act_chatter;
  pb->n_chatter = fmu_n_chatter;
}

int fmu_cs_start(fmu_inst *m) {
  cosim_problem pb;
  cosim_stats st;
  cs_data *d;
  int i, rc;
  double t;
  fmu_cs_free(m);
  d = cs_data_new();
  if (!d) return -1;
  m->cs = d;
  if (!d->yrow || !d->yprow || !d->mrow || !d->ev_t || !d->ev_i || !d->ev_d) return cs_fail(m, "out of memory");
  for (i = 0; i < fmu_n; i++) m->cs_atol[i] = fmu_atol_fraction;
  memset(&pb, 0, sizeof(pb));
  problem_solver(m, &pb);
  problem_events(m, &pb);
  d->h = cosim_create(&pb, &st);
  if (!d->h) {
    fmu_logf(m, FMU_ERROR, "logStatusError", "cannot create the IDA instance: %s", st.message);
    return -1;
  }
  /* a restored state (te_next > 0): its time events are behind it */
  rc = cosim_start_resume(d->h, m->z, m->zp, m->mode, m->te_next);
  if (rc < 0) return cs_fail(m, "IDA start (consistent initial conditions)");
  m->te_next = d->h->te_next;   /* time events at or before the start are applied by cosim_start (not logged) */
  cosim_get_state(d->h, &t, m->z, m->zp, m->mode);
  m->solved = 1;
  m->inputs_changed = 0;
  m->state_taken = 0;
  return 0;
}

/* IDA restarted at the FMU's current point (new inputs, or an FMU state taken or restored here) */
int fmu_cs_restart(fmu_inst *m, int fresh) {
  cs_data *d = (cs_data *)m->cs;
  cosim_handle *h;
  if (!d || !d->h) return fmu_cs_start(m);
  h = d->h;
  cosim_set_params(h, m->p, fmu_nominal, fmu_row_nominal);
  memcpy(N_VGetArrayPointer(h->yy), m->z, sizeof(double) * (size_t)fmu_n);
  memcpy(N_VGetArrayPointer(h->yp), m->zp, sizeof(double) * (size_t)fmu_n);
  if (fmu_n_modes > 0) memcpy(h->mode, m->mode, sizeof(int) * (size_t)fmu_n_modes);
  h->finished = 0;
  h->st.status = 0;
  h->te_next = m->te_next;
  if (fresh) cosim_events_restart(&h->ev);
  m->state_taken = 0;
  if (cosim_reinit(h, m->t) < 0) return cs_fail(m, "IDA restart (consistent initial conditions)");
  h->st.t = m->t;
  cosim_get_state(h, &m->t, m->z, m->zp, m->mode);
  m->solved = 1;
  m->inputs_changed = 0;
  return 0;
}

/* the driver's output for one step: one row and the step's event log */
static cosim_chunk one_row(cs_data *d) {
  cosim_chunk c;
  memset(&c, 0, sizeof(c));
  c.max_rows = 1;
  c.t = d->trow;
  c.y = d->yrow;
  c.yp = d->yprow;
  c.mode = d->mrow;
  c.max_ev = d->cap;
  c.ev_t = d->ev_t;
  c.ev_i = d->ev_i;
  c.ev_d = d->ev_d;
  return c;
}

int fmu_cs_step(fmu_inst *m, double t, double hstep) {
  cs_data *d = (cs_data *)m->cs;
  cosim_handle *h;
  int guard;
  if (!d || !d->h) return cs_fail(m, "doStep before initialization");
  if (hstep == 0.0) return 0;
  /* A state taken at t is a restart point: the run that goes on from here and every run restored to
     here restart IDA from the same values, so they are the same computation, bit for bit (IDA's
     history, its order and step size, is not part of the state). */
  if ((m->inputs_changed || m->state_taken) && fmu_cs_restart(m, m->state_taken) != 0) return -1;
  h = d->h;
  h->pb.t0 = t;
  h->pb.dt = hstep;
  h->k = 1;
  h->finished = 0;
  for (guard = 0; guard < 1000000; guard++) {
    cosim_chunk c = one_row(d);
    int status = cosim_advance(h, &c);
    m->n_events += c.n_ev;
    if (c.n_ev > 0) m->last_event = d->ev_t[c.n_ev - 1];
    if (status < 0 || status == COSIM_CHATTER || status == COSIM_EVENT_LOG_FULL ||
        status == COSIM_BLOCK_FAILED)
      return cs_fail(m, "IDA integration");
    if (c.n_rows >= 1) break;
  }
  memcpy(m->z, d->yrow, sizeof(double) * (size_t)fmu_n);
  memcpy(m->zp, d->yprow, sizeof(double) * (size_t)fmu_n);
  if (fmu_n_modes > 0) memcpy(m->mode, d->mrow, sizeof(int) * (size_t)fmu_n_modes);
  m->te_next = h->te_next;
  m->t = d->trow[0];
  m->solved = 1;
  return 0;
}
