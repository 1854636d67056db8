/*
 * ida_driver.h -- the native IDA driver's handle and entry points (ida_driver.c).
 *
 * cosim_problem and cosim_stats are mirrored by ctypes in cosim/solver/native/backend.py (keep
 * their layouts); the handle itself is private to the driver and to the FMU's Co-Simulation
 * (cosim/fmi/exporter/runtime/fmu_cs.c), which moves its output grid between steps.
 */
#ifndef COSIM_IDA_DRIVER_H
#define COSIM_IDA_DRIVER_H

#include "cosim_model.h"
#include "sundials_decls.h"
#include "block_solver.h"
#include "events.h"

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
  /* Newton's convergence test: IDASetNonlinConvCoef (0: IDA's 0.33) and the floor of the rate
     constant rate / (1 - rate) (0: IDA's own test; > 0: conv_test in ida_driver.c, and IDACalcIC's
     iteration limits raised) */
  double nonlin_conv_coef, newton_rate_floor;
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

/* One chunk of cosim_advance's output: capacities and buffers in, counts out. */
typedef struct {
  int max_rows;                 /* output rows the buffers hold */
  double *t, *y, *yp;           /* max_rows, max_rows * n, max_rows * n */
  int *mode;                    /* max_rows * n_modes */
  int n_rows;                   /* rows stored */
  int max_ev;                   /* event-log entries the buffers hold (at least n_events + n_time_events + 1) */
  double *ev_t;                 /* time of each logged event */
  int *ev_i, *ev_d;             /* its index and direction (0: a time event) */
  int n_ev;                     /* events logged */
} cosim_chunk;

typedef struct cosim_handle {
  cosim_problem pb;
  cosim_ctx ctx;
  cosim_stats st;
  cosim_event_table evt;
  cosim_interp ev;
  cosim_chunk *chunk;   /* the chunk being filled (the event log's hook writes into it) */
  SUNContext sctx;
  N_Vector yy, yp, atol, idv, ele, ewt;
  SUNMatrix A;
  SUNLinearSolver LS;
  SUNNonlinearSolver NLS;
  double nl_rate_ss, nl_oldnrm;   /* the Newton convergence test's rate estimate (conv_test) */
  void *mem;
  double *p, *nominal, *row_nominal, *jv, *bx, *bxp, *br, *bJ, *bg;
  int *mode, *rootsfound, *block_jac_off;
  int n_gen_events, bmax_rows, bmax_dep;
  int counted;   /* the current IDA segment's counters are in st already */
  long k;        /* next output row */
  int te_next;   /* next time event */
  int started, finished;
  double t_recovered;   /* time of the last recovery restart (or t0) */
  int term_block;       /* a block that ended the run at its event (COSIM_BLOCK_TERMINATE), or -1 */
  double *ck_y, *ck_yp; /* the state IDA last returned (an output row, an event, a restart): a recovery
                           that cannot re-initialise at the failed step's start goes back there */
} cosim_handle;

cosim_handle *cosim_create(const cosim_problem *pb, cosim_stats *st);
void cosim_free(cosim_handle *h);
int cosim_start(cosim_handle *h, const double *y0, const double *yp0, const int *mode0);
/* cosim_start from a restored state whose time events before te_next are behind it (te_next > 0:
   none is applied at the start; the cursor is put there) */
int cosim_start_resume(cosim_handle *h, const double *y0, const double *yp0, const int *mode0,
                       int te_next);
int cosim_advance(cosim_handle *h, cosim_chunk *out);
/* IDAReInit + consistent initialisation at t from the handle's current y, y' (a restart) */
int cosim_reinit(cosim_handle *h, double t);
void cosim_get_stats(cosim_handle *h, cosim_stats *out);
void cosim_get_state(cosim_handle *h, double *t, double *y, double *yp, int *mode);
int cosim_set_params(cosim_handle *h, const double *p, const double *nominal,
                     const double *row_nominal);

#endif
