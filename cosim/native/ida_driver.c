/*
 * cosim native IDA driver.
 *
 * Runs the whole SUNDIALS IDA integration loop (output times, root finding,
 * mode switches, re-initialisation, chatter detection) in C.  It is compiled
 * together with a *generated* model C file which defines
 *
 *   cosim_residual, cosim_jacobian, cosim_events, cosim_outputs
 *
 * and linked against the SUNDIALS shared libraries shipped in the
 * scikit-sundae wheel.  That wheel ships no headers, so every SUNDIALS type
 * and function used here is declared by hand below (SUNDIALS 7.x, double
 * precision, 32-bit sunindextype, no MPI).
 *
 * The call sequence mirrors the sksundae-based Python reference backend
 * exactly so that both take the same IDA steps:
 *   setup -> IDACalcIC(YA_YDP_INIT, t0+dt) -> for each output time:
 *   IDASetStopTime(t_end); IDASolve(t_out[k], NORMAL); IDAClearStopTime
 *   and on a mode change IDAReInit(tret) + IDACalcIC(tret+dt).
 *
 * Compile: gcc -O2 -fPIC -shared -ffp-contract=off -std=c99 ...
 */
#include <math.h>
#include <float.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* ------------------------------------------------------------------ */
/* Hand-written SUNDIALS 7.x declarations                              */
/* ------------------------------------------------------------------ */
typedef double sunrealtype;
typedef int sunindextype;
typedef int sunbooleantype;
typedef int SUNComm;
typedef int SUNErrCode;
#define SUN_COMM_NULL 0

typedef struct _SUNContext *SUNContext;
typedef struct _generic_N_Vector *N_Vector;
typedef struct _generic_SUNMatrix *SUNMatrix;
typedef struct _generic_SUNLinearSolver *SUNLinearSolver;

typedef void (*SUNErrHandlerFn)(int line, const char *func, const char *file,
                                const char *msg, SUNErrCode err_code,
                                void *err_user_data, SUNContext sunctx);

SUNErrCode SUNContext_Create(SUNComm comm, SUNContext *sunctx);
SUNErrCode SUNContext_Free(SUNContext *sunctx);
SUNErrCode SUNContext_ClearErrHandlers(SUNContext sunctx);
SUNErrCode SUNContext_PushErrHandler(SUNContext sunctx, SUNErrHandlerFn err_fn,
                                     void *err_user_data);

N_Vector N_VNew_Serial(sunindextype vec_length, SUNContext sunctx);
sunrealtype *N_VGetArrayPointer(N_Vector v);
void N_VDestroy(N_Vector v);

SUNMatrix SUNDenseMatrix(sunindextype M, sunindextype N, SUNContext sunctx);
sunrealtype *SUNDenseMatrix_Data(SUNMatrix A);
void SUNMatDestroy(SUNMatrix A);

SUNLinearSolver SUNLinSol_Dense(N_Vector y, SUNMatrix A, SUNContext sunctx);
SUNErrCode SUNLinSolFree(SUNLinearSolver S);

typedef int (*IDAResFn)(sunrealtype tt, N_Vector yy, N_Vector yp, N_Vector rr,
                        void *user_data);
typedef int (*IDARootFn)(sunrealtype t, N_Vector y, N_Vector yp,
                         sunrealtype *gout, void *user_data);
typedef int (*IDALsJacFn)(sunrealtype tt, sunrealtype c_j, N_Vector y,
                          N_Vector yp, N_Vector r, SUNMatrix Jac,
                          void *user_data, N_Vector tmp1, N_Vector tmp2,
                          N_Vector tmp3);

#define IDA_NORMAL 1
#define IDA_YA_YDP_INIT 1
#define IDA_SUCCESS 0
#define IDA_TSTOP_RETURN 1
#define IDA_ROOT_RETURN 2
#define IDA_MEM_FAIL (-21)

void *IDACreate(SUNContext sunctx);
int IDAInit(void *ida_mem, IDAResFn res, sunrealtype t0, N_Vector yy0,
            N_Vector yp0);
int IDAReInit(void *ida_mem, sunrealtype t0, N_Vector yy0, N_Vector yp0);
int IDASVtolerances(void *ida_mem, sunrealtype reltol, N_Vector abstol);
int IDASetLinearSolver(void *ida_mem, SUNLinearSolver LS, SUNMatrix A);
int IDASetJacFn(void *ida_mem, IDALsJacFn jac);
int IDASetUserData(void *ida_mem, void *user_data);
int IDASetMaxNonlinIters(void *ida_mem, int maxcor);
int IDASetMaxConvFails(void *ida_mem, int maxncf);
int IDARootInit(void *ida_mem, int nrtfn, IDARootFn g);
int IDASetRootDirection(void *ida_mem, int *rootdir);
int IDASetId(void *ida_mem, N_Vector id);
int IDASetInitStep(void *ida_mem, sunrealtype hin);
int IDASetMinStep(void *ida_mem, sunrealtype hmin);
int IDASetMaxStep(void *ida_mem, sunrealtype hmax);
int IDASetMaxOrd(void *ida_mem, int maxord);
int IDASetMaxNumSteps(void *ida_mem, long int mxsteps);
int IDACalcIC(void *ida_mem, int icopt, sunrealtype tout1);
int IDAGetConsistentIC(void *ida_mem, N_Vector yy0_mod, N_Vector yp0_mod);
int IDASetStopTime(void *ida_mem, sunrealtype tstop);
int IDAClearStopTime(void *ida_mem);
int IDASolve(void *ida_mem, sunrealtype tout, sunrealtype *tret, N_Vector yret,
             N_Vector ypret, int itask);
int IDAGetRootInfo(void *ida_mem, int *rootsfound);
int IDAGetNumSteps(void *ida_mem, long int *nsteps);
int IDAGetNumResEvals(void *ida_mem, long int *nrevals);
int IDAGetNumJacEvals(void *ida_mem, long int *njevals);
int IDAGetNumLinResEvals(void *ida_mem, long int *nrevalsLS);
int IDAGetNumNonlinSolvIters(void *ida_mem, long int *nniters);
int IDAGetNumNonlinSolvConvFails(void *ida_mem, long int *nnfails);
int IDAGetNumErrTestFails(void *ida_mem, long int *netfails);
int IDAGetNumGEvals(void *ida_mem, long int *ngevals);
int IDAGetErrWeights(void *ida_mem, N_Vector eweight);
int IDAGetEstLocalErrors(void *ida_mem, N_Vector ele);
int IDAGetCurrentTime(void *ida_mem, sunrealtype *tcur);
void IDAFree(void **ida_mem);

/* ------------------------------------------------------------------ */
/* Generated model ABI                                                 */
/* ------------------------------------------------------------------ */
void cosim_residual(double t, const double *y, const double *yp,
                    const double *p, const int *mode, double *res);
void cosim_jacobian(double t, const double *y, const double *yp,
                    const double *p, const int *mode, double cj, double *J);
void cosim_events(double t, const double *y, const double *yp,
                  const double *p, const int *mode, double *g);
void cosim_outputs(double t, const double *y, const double *yp,
                   const double *p, const int *mode, double *out);

/* ------------------------------------------------------------------ */
/* Public driver structs (mirrored by ctypes in cosim/native_backend)  */
/* ------------------------------------------------------------------ */
typedef struct {
  int n, n_events, n_modes, n_params, n_outputs, n_out;
  double rtol, t0, t_end, first_step, min_step, max_step, calc_init_dt;
  int max_order, max_nonlin_iters, max_conv_fails;
  long max_num_steps;
  const double *atol, *id, *t_out;
  const int *ev_direction;
  const int *ev_mode_index;
  const int *ev_trans_start, *ev_trans_count, *trans_from, *trans_to;
  double chatter_window;
  int chatter_warn, chatter_max;
  int max_events;
} cosim_problem;

typedef struct {
  long steps, res_evals, jac_evals, lin_res_evals, nonlin_iters,
      nonlin_conv_fails, err_test_fails, root_evals;
  int reinits, n_events, spurious_roots, status, fail_var, fail_event,
      warn_event, n_done;
  double t_fail, warn_time;
  char message[512];
} cosim_stats;

/* status codes besides the (negative) IDA flags */
#define COSIM_OK 0
#define COSIM_CHATTER 1
#define COSIM_EVENT_LOG_FULL 2
#define COSIM_BAD_INPUT (-100)
#define COSIM_NO_MEMORY (-101)

/* ------------------------------------------------------------------ */
/* Callbacks                                                           */
/* ------------------------------------------------------------------ */
typedef struct {
  int n;
  const double *p;
  const int *mode; /* points to the caller's live mode array */
} cosim_udata;

static int res_wrapper(sunrealtype t, N_Vector yy, N_Vector yp, N_Vector rr,
                       void *ud) {
  cosim_udata *u = (cosim_udata *)ud;
  cosim_residual(t, N_VGetArrayPointer(yy), N_VGetArrayPointer(yp), u->p,
                 u->mode, N_VGetArrayPointer(rr));
  return 0;
}

static int jac_wrapper(sunrealtype t, sunrealtype cj, N_Vector yy, N_Vector yp,
                       N_Vector rr, SUNMatrix J, void *ud, N_Vector t1,
                       N_Vector t2, N_Vector t3) {
  cosim_udata *u = (cosim_udata *)ud;
  double *data = SUNDenseMatrix_Data(J);
  (void)rr; (void)t1; (void)t2; (void)t3;
  memset(data, 0, sizeof(double) * (size_t)u->n * (size_t)u->n);
  cosim_jacobian(t, N_VGetArrayPointer(yy), N_VGetArrayPointer(yp), u->p,
                 u->mode, cj, data);
  return 0;
}

static int root_wrapper(sunrealtype t, N_Vector yy, N_Vector yp,
                        sunrealtype *g, void *ud) {
  cosim_udata *u = (cosim_udata *)ud;
  cosim_events(t, N_VGetArrayPointer(yy), N_VGetArrayPointer(yp), u->p,
               u->mode, g);
  return 0;
}

static void err_handler(int line, const char *func, const char *file,
                        const char *msg, SUNErrCode err_code, void *ud,
                        SUNContext ctx) {
  cosim_stats *st = (cosim_stats *)ud;
  (void)line; (void)file; (void)ctx;
  snprintf(st->message, sizeof(st->message), "[%s, error %d] %s",
           func ? func : "?", (int)err_code, msg ? msg : "");
}

/* ------------------------------------------------------------------ */
/* Helpers                                                             */
/* ------------------------------------------------------------------ */
static void add_counters(void *mem, cosim_stats *st) {
  long v;
  v = 0; IDAGetNumSteps(mem, &v); st->steps += v;
  v = 0; IDAGetNumResEvals(mem, &v); st->res_evals += v;
  v = 0; IDAGetNumJacEvals(mem, &v); st->jac_evals += v;
  v = 0; IDAGetNumLinResEvals(mem, &v); st->lin_res_evals += v;
  v = 0; IDAGetNumNonlinSolvIters(mem, &v); st->nonlin_iters += v;
  v = 0; IDAGetNumNonlinSolvConvFails(mem, &v); st->nonlin_conv_fails += v;
  v = 0; IDAGetNumErrTestFails(mem, &v); st->err_test_fails += v;
  v = 0; IDAGetNumGEvals(mem, &v); st->root_evals += v;
}

static void store_row(int k, int n, int n_modes, N_Vector yy, N_Vector yp,
                      const int *mode, double *y_out, double *yp_out,
                      int *mode_out) {
  memcpy(y_out + (size_t)k * n, N_VGetArrayPointer(yy), sizeof(double) * n);
  memcpy(yp_out + (size_t)k * n, N_VGetArrayPointer(yp), sizeof(double) * n);
  if (n_modes > 0)
    memcpy(mode_out + (size_t)k * n_modes, mode, sizeof(int) * n_modes);
}

/* argmax_i |ele_i * ewt_i|; the first NaN wins (like numpy.argmax). */
static int failing_variable(void *mem, N_Vector ele, N_Vector ewt, int n) {
  double *e, *w, best = -1.0;
  int i, arg = -1;
  if (IDAGetEstLocalErrors(mem, ele) < 0) return -1;
  if (IDAGetErrWeights(mem, ewt) < 0) return -1;
  e = N_VGetArrayPointer(ele);
  w = N_VGetArrayPointer(ewt);
  for (i = 0; i < n; i++) {
    double v = fabs(e[i] * w[i]);
    if (v != v) return i;
    if (v > best) { best = v; arg = i; }
  }
  return arg;
}

/* ------------------------------------------------------------------ */
/* Entry points                                                        */
/* ------------------------------------------------------------------ */
int cosim_solve(const cosim_problem *pb, const double *p, int *mode,
                double *y0, double *yp0, double *y_out, double *yp_out,
                int *mode_out, double *ev_t, int *ev_index, int *ev_dir,
                cosim_stats *st) {
  SUNContext ctx = NULL;
  N_Vector yy = NULL, yp = NULL, atol = NULL, idv = NULL, ele = NULL,
           ewt = NULL;
  SUNMatrix A = NULL;
  SUNLinearSolver LS = NULL;
  void *mem = NULL;
  int *rootsfound = NULL, *chat_count = NULL, *chat_head = NULL;
  double *chat_times = NULL;
  int chat_cap = 1;
  cosim_udata ud;
  int n, i, k, flag, status = COSIM_OK;
  int tail = 1; /* do the final counter accumulation */
  sunrealtype tret = 0.0;

  memset(st, 0, sizeof(*st));
  st->fail_var = -1;
  st->fail_event = -1;
  st->warn_event = -1;
  st->t_fail = NAN;
  st->warn_time = NAN;

  n = pb->n;
  if (n <= 0 || pb->n_out < 1 || pb->n_events < 0 || pb->n_modes < 0) {
    snprintf(st->message, sizeof(st->message), "invalid problem dimensions");
    st->status = COSIM_BAD_INPUT;
    return COSIM_BAD_INPUT;
  }
  for (i = 0; i < pb->n_events; i++) {
    int slot = pb->ev_mode_index[i];
    if (slot >= pb->n_modes ||
        (slot >= 0 && (pb->ev_trans_start[i] < 0 || pb->ev_trans_count[i] < 0))) {
      snprintf(st->message, sizeof(st->message),
               "invalid event description for event %d", i);
      st->status = COSIM_BAD_INPUT;
      return COSIM_BAD_INPUT;
    }
  }

  if (SUNContext_Create(SUN_COMM_NULL, &ctx) != 0 || ctx == NULL) {
    snprintf(st->message, sizeof(st->message), "SUNContext_Create failed");
    st->status = COSIM_NO_MEMORY;
    return COSIM_NO_MEMORY;
  }
  SUNContext_ClearErrHandlers(ctx);
  SUNContext_PushErrHandler(ctx, err_handler, (void *)st);

  ud.n = n;
  ud.p = p;
  ud.mode = mode;

  yy = N_VNew_Serial(n, ctx);
  yp = N_VNew_Serial(n, ctx);
  atol = N_VNew_Serial(n, ctx);
  idv = N_VNew_Serial(n, ctx);
  ele = N_VNew_Serial(n, ctx);
  ewt = N_VNew_Serial(n, ctx);
  if (pb->n_events > 0) rootsfound = (int *)calloc(pb->n_events, sizeof(int));
  if (pb->n_modes > 0) {
    chat_cap = (pb->chatter_max > pb->chatter_warn ? pb->chatter_max
                                                   : pb->chatter_warn) + 1;
    if (chat_cap < 1) chat_cap = 1;
    chat_count = (int *)calloc(pb->n_modes, sizeof(int));
    chat_head = (int *)calloc(pb->n_modes, sizeof(int));
    chat_times = (double *)calloc((size_t)pb->n_modes * chat_cap,
                                  sizeof(double));
  }
  if (!yy || !yp || !atol || !idv || !ele || !ewt ||
      (pb->n_events > 0 && !rootsfound) ||
      (pb->n_modes > 0 && (!chat_count || !chat_head || !chat_times))) {
    snprintf(st->message, sizeof(st->message), "memory allocation failed");
    status = COSIM_NO_MEMORY;
    tail = 0;
    goto cleanup;
  }
  memcpy(N_VGetArrayPointer(yy), y0, sizeof(double) * n);
  memcpy(N_VGetArrayPointer(yp), yp0, sizeof(double) * n);
  memcpy(N_VGetArrayPointer(atol), pb->atol, sizeof(double) * n);
  memcpy(N_VGetArrayPointer(idv), pb->id, sizeof(double) * n);

  A = SUNDenseMatrix(n, n, ctx);
  if (A) LS = SUNLinSol_Dense(yy, A, ctx);
  if (A && LS) mem = IDACreate(ctx);
  if (!A || !LS || !mem) {
    if (!st->message[0])
      snprintf(st->message, sizeof(st->message), "SUNDIALS allocation failed");
    status = COSIM_NO_MEMORY;
    tail = 0;
    goto cleanup;
  }

  /* ---- 1. setup (same order as sksundae) ---- */
#define CHECK(call)                                                        \
  do {                                                                     \
    flag = (call);                                                         \
    if (flag < 0) {                                                        \
      if (!st->message[0])                                                 \
        snprintf(st->message, sizeof(st->message), "%s failed (%d)", #call, \
                 flag);                                                    \
      status = flag;                                                       \
      tail = 0;                                                            \
      goto cleanup;                                                        \
    }                                                                      \
  } while (0)

  CHECK(IDASetUserData(mem, (void *)&ud));
  CHECK(IDAInit(mem, res_wrapper, pb->t0, yy, yp));
  CHECK(IDASVtolerances(mem, pb->rtol, atol));
  CHECK(IDASetLinearSolver(mem, LS, A));
  CHECK(IDASetJacFn(mem, jac_wrapper));
  CHECK(IDASetMaxNonlinIters(mem, pb->max_nonlin_iters));
  CHECK(IDASetMaxConvFails(mem, pb->max_conv_fails));
  if (pb->n_events > 0) {
    CHECK(IDARootInit(mem, pb->n_events, root_wrapper));
    /* IDASetRootDirection copies the array; cast away const for the API */
    CHECK(IDASetRootDirection(mem, (int *)pb->ev_direction));
  }
  CHECK(IDASetId(mem, idv));
  CHECK(IDASetInitStep(mem, pb->first_step));
  CHECK(IDASetMinStep(mem, pb->min_step));
  CHECK(IDASetMaxStep(mem, pb->max_step));
  CHECK(IDASetMaxOrd(mem, pb->max_order));
  CHECK(IDASetMaxNumSteps(mem, pb->max_num_steps));
#undef CHECK

  /* ---- 2. consistent initial conditions ---- */
  flag = IDACalcIC(mem, IDA_YA_YDP_INIT, pb->t0 + pb->calc_init_dt);
  if (flag >= 0) flag = IDAGetConsistentIC(mem, yy, yp);
  if (flag < 0) {
    char sm[512];
    memcpy(sm, st->message, sizeof(sm));
    sm[sizeof(sm) - 1] = 0;
    snprintf(st->message, sizeof(st->message),
             "consistent initialisation failed at t=%.17g: %.400s", pb->t0, sm);
    st->t_fail = pb->t0;
    status = flag;
    st->n_done = 0;
    goto cleanup;
  }
  store_row(0, n, pb->n_modes, yy, yp, mode, y_out, yp_out, mode_out);

  /* ---- 3. main loop over output times ---- */
  k = 1;
  while (k < pb->n_out) {
    IDASetStopTime(mem, pb->t_end);
    flag = IDASolve(mem, pb->t_out[k], &tret, yy, yp, IDA_NORMAL);
    IDAClearStopTime(mem);

    if (flag < 0) {
      sunrealtype tc = tret;
      IDAGetCurrentTime(mem, &tc);
      st->t_fail = tc;
      st->fail_var = failing_variable(mem, ele, ewt, n);
      if (!st->message[0])
        snprintf(st->message, sizeof(st->message), "IDASolve failed (%d)",
                 flag);
      status = flag;
      break;
    }

    if (flag == IDA_ROOT_RETURN) {
      int changed = 0, stop = 0;
      IDAGetRootInfo(mem, rootsfound);
      for (i = 0; i < pb->n_events && !stop; i++) {
        int slot, j, found = -1;
        if (rootsfound[i] == 0) continue;
        slot = pb->ev_mode_index[i];
        if (slot >= 0) {
          for (j = pb->ev_trans_start[i];
               j < pb->ev_trans_start[i] + pb->ev_trans_count[i]; j++) {
            if (pb->trans_from[j] == mode[slot]) { found = j; break; }
          }
          if (found < 0) { st->spurious_roots++; continue; }
        }
        /* this event gets logged */
        if (st->n_events >= pb->max_events) {
          snprintf(st->message, sizeof(st->message),
                   "event log full (max_events=%d) at t=%.17g (event %d)",
                   pb->max_events, tret, i);
          st->t_fail = tret;
          st->fail_event = i;
          status = COSIM_EVENT_LOG_FULL;
          stop = 1;
          break;
        }
        ev_t[st->n_events] = tret;
        ev_index[st->n_events] = i;
        ev_dir[st->n_events] = rootsfound[i];
        st->n_events++;
        if (slot < 0) continue;

        /* mode switch */
        mode[slot] = pb->trans_to[found];
        changed = 1;
        {
          double *ts = chat_times + (size_t)slot * chat_cap;
          int c, cnt = 0;
          ts[chat_head[slot]] = tret;
          chat_head[slot] = (chat_head[slot] + 1) % chat_cap;
          if (chat_count[slot] < chat_cap) chat_count[slot]++;
          for (c = 0; c < chat_count[slot]; c++)
            if (tret - ts[c] <= pb->chatter_window) cnt++;
          if (pb->chatter_warn > 0 && cnt > pb->chatter_warn &&
              st->warn_event < 0) {
            st->warn_event = i;
            st->warn_time = tret;
          }
          if (pb->chatter_max > 0 && cnt > pb->chatter_max) {
            snprintf(st->message, sizeof(st->message),
                     "chattering: mode slot %d changed %d times within %g s "
                     "(event %d, t=%.17g)",
                     slot, cnt, pb->chatter_window, i, tret);
            st->fail_event = i;
            st->t_fail = tret;
            status = COSIM_CHATTER;
            stop = 1;
            break;
          }
        }
      }
      if (stop) break;

      if (changed) {
        add_counters(mem, st);
        flag = IDAReInit(mem, tret, yy, yp);
        if (flag >= 0)
          flag = IDACalcIC(mem, IDA_YA_YDP_INIT, tret + pb->calc_init_dt);
        if (flag >= 0) flag = IDAGetConsistentIC(mem, yy, yp);
        st->reinits++;
        if (flag < 0) {
          char sm[512];
          memcpy(sm, st->message, sizeof(sm));
          sm[sizeof(sm) - 1] = 0;
          snprintf(st->message, sizeof(st->message),
                   "consistent initialisation failed at t=%.17g: %.400s", tret,
                   sm);
          st->t_fail = tret;
          status = flag;
          break;
        }
      }
      /* A root located (to round-off) at the requested output time
         t_out[k]: asking IDASolve for the same tout again would either
         return the same root forever (no re-init: IDA re-detects the zero
         at tlo == thi == tout) or be refused with "tout too close to t0"
         (after IDAReInit).  So the current state (post re-init if the mode
         changed) is stored as row k directly.  Same closeness test as
         IDASolve's first-call check. */
      {
        double tout = pb->t_out[k];
        double tdist = fabs(tout - tret);
        if (tdist == 0.0 ||
            tdist < 2.0 * DBL_EPSILON * (fabs(tret) + fabs(tout))) {
          store_row(k, n, pb->n_modes, yy, yp, mode, y_out, yp_out, mode_out);
          k++;
        }
      }
      continue; /* otherwise ask for the same t_out[k] again */
    }

    /* IDA_SUCCESS or IDA_TSTOP_RETURN */
    store_row(k, n, pb->n_modes, yy, yp, mode, y_out, yp_out, mode_out);
    k++;
  }
  st->n_done = k;

cleanup:
  if (mem && tail) add_counters(mem, st);
  if (status == COSIM_OK) st->message[0] = 0;
  st->status = status;
  if (mem) IDAFree(&mem);
  if (LS) SUNLinSolFree(LS);
  if (A) SUNMatDestroy(A);
  if (yy) N_VDestroy(yy);
  if (yp) N_VDestroy(yp);
  if (atol) N_VDestroy(atol);
  if (idv) N_VDestroy(idv);
  if (ele) N_VDestroy(ele);
  if (ewt) N_VDestroy(ewt);
  free(rootsfound);
  free(chat_count);
  free(chat_head);
  free(chat_times);
  if (ctx) SUNContext_Free(&ctx);
  return status;
}

void cosim_outputs_batch(int nt, int n, int n_modes, int n_outputs,
                         const double *t, const double *y, const double *yp,
                         const double *p, const int *modes, double *out) {
  int i;
  for (i = 0; i < nt; i++) {
    cosim_outputs(t[i], y + (size_t)i * n, yp + (size_t)i * n, p,
                  modes + (size_t)i * n_modes, out + (size_t)i * n_outputs);
  }
}

/* ABI/version probe for the Python side */
int cosim_driver_abi_version(void) { return 1; }
int cosim_sizeof_problem(void) { return (int)sizeof(cosim_problem); }
int cosim_sizeof_stats(void) { return (int)sizeof(cosim_stats); }
