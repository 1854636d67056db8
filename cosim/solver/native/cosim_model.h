/*
 * cosim_model.h -- the one ABI shared by the fixed driver (ida_driver.c), the generated model
 * (cosim.compiler.codegen) and external blocks (cosim.solver.blocks; later FMU adapters).
 *
 * Every generated function receives the model context: runtime parameters, the live mode
 * array, the variable and row nominals and the element tables. None of them changes the
 * compiled code: a new parameter value, a new lattice size or a new connectivity is data.
 *
 * Status codes of the driver are defined here only; cosim/solver/native/backend.py reads them
 * through cosim_status_code().
 */
#ifndef COSIM_MODEL_H
#define COSIM_MODEL_H

#define COSIM_ABI_VERSION 2

/* ---- status codes (besides negative IDA flags) ---- */
#define COSIM_RUNNING 0          /* advance: more to do */
#define COSIM_FINISHED 1         /* advance: reached t_end */
#define COSIM_CHATTER 2          /* stopped by the chatter guard */
#define COSIM_EVENT_LOG_FULL 3   /* more events than max_events */
#define COSIM_BLOCK_FAILED 4     /* an external block returned an error */
#define COSIM_BAD_INPUT (-100)
#define COSIM_NO_MEMORY (-101)
#define COSIM_INIT_FAILED (-102) /* consistent initialisation (IDACalcIC) failed */

/* ---- consistent initialisation: IDACalcIC's fictitious step tout1 - t, tried as is, then 100 times
   longer, then 100 times shorter (both backends; cosim/solver/abi.py reads these lines) ---- */
#define COSIM_IC_STEP_SCALES {1.0, 100.0, 0.01}
#define COSIM_IC_STEP_COUNT 3

/* ---- element tables: one per element kind (runtime data) ---- */
typedef struct {
  int count;          /* number of elements */
  int n_var;          /* local variables per element */
  int n_row;          /* local rows per element */
  int n_param;        /* per-element parameters */
  int n_jac;          /* local Jacobian entries per element */
  const int *var;     /* count*n_var global variable indices */
  const int *row;     /* count*n_row global row indices */
  const int *jac;     /* count*n_jac slots into the Jacobian value array */
  const double *param;/* count*n_param values */
} cosim_elements;

typedef struct {
  const double *p;            /* runtime parameters */
  const int *mode;            /* live mode array (one slot per mode) */
  const double *nominal;      /* variable nominals (y = nominal * z) */
  const double *row_nominal;  /* residual row nominals */
  const cosim_elements *elements;
  int n_kinds;
  int n;                      /* number of unknowns */
} cosim_ctx;

/* ---- generated model ---- */
void cosim_residual(const cosim_ctx *c, double t, const double *y, const double *yp, double *res);
/* jv: the Jacobian dF/dz + cj dF/dz' in the system's CSC pattern order (nnz values) */
void cosim_jacobian(const cosim_ctx *c, double t, const double *y, const double *yp, double cj,
                    double *jv);
void cosim_events(const cosim_ctx *c, double t, const double *y, const double *yp, double *g);
/* computes out[k] only where want[k] != 0 */
void cosim_outputs(const cosim_ctx *c, double t, const double *y, const double *yp, const int *want,
                   double *out);
/* applies reset k (an event's new state values) to y */
void cosim_reset(const cosim_ctx *c, int k, double t, double *y, const double *yp);

/* ---- external blocks ----
 * A block owns some rows of the DAE. The driver hands it the physical values (not scaled) of
 * the variables it depends on, x = nominal * z, and their derivatives, and scales what comes
 * back. Functions return 0 on success, nonzero on failure. */
/* event_update's return value for a block that ends the run (completed) at this event */
#define COSIM_BLOCK_TERMINATE 2

typedef struct cosim_block {
  void *self;
  int n_rows;        /* rows the block fills */
  const int *rows;   /* their global row indices */
  int n_dep;         /* variables its rows and indicators depend on */
  const int *dep;    /* their global variable indices */
  int n_ev;          /* event indicators */
  /* res[k] = F_k(t, x, xp), k < n_rows */
  int (*residual)(void *self, double t, const double *x, const double *xp, double *res);
  /* optional (NULL: finite differences over dep): column-major n_rows x n_dep,
     J[k + n_rows*d] = dF_k/dx_d + cj dF_k/dxp_d */
  int (*jacobian)(void *self, double t, const double *x, const double *xp, double cj,
                  double *J);
  /* optional when n_ev == 0: g[i], i < n_ev */
  int (*events)(void *self, double t, const double *x, const double *xp, double *g);
  /* after one of its indicators fired: may change x (its own states); *changed = 1 if so.
     Returns 0, COSIM_BLOCK_TERMINATE (the block ends the run here, completed: an FMU's
     terminateSimulation; message() says why) or another nonzero value (a failure) */
  int (*event_update)(void *self, double t, double *x, int *changed);
  void (*free)(void *self);
  /* optional (NULL: none): the block's next scheduled event after time t (INFINITY: none).
     The driver stops there exactly (IDASetStopTime) and applies the action of the block's last
     indicator (which should stay nonzero), i.e. calls event_update; an FMU's time events. */
  double (*next_time)(void *self, double t);
  /* optional: called by cosim_start, at every start and restart, before the initialisation;
     x as for event_update (may set the block's own initial values; *changed = 1 if so) */
  int (*start)(void *self, double t0, double *x, int *changed);
  /* nonzero: the events at next_time are not logged (a CS FMU's communication points) */
  int quiet_next_time;
  /* optional: what went wrong after a call returned nonzero (the driver quotes it) */
  const char *(*message)(void *self);
} cosim_block;

#endif
