/*
 * fmu_model.h -- the FMU runtime of cosim (fixed code, shipped in every exported FMU's sources/).
 *
 * An exported FMU is four pieces of C:
 *   model.c        the scene's generated model (cosim.compiler.codegen.c_source, the ABI of cosim_model.h:
 *                  the very code the simulator's native backend compiles);
 *   fmu_data.c     generated tables: sizes, start values, nominals, the Jacobian pattern, the event
 *                  table, the value references, and the derivatives with respect to the FMU's
 *                  inputs and of its outputs (cosim.fmi.exporter.csource);
 *   fmu_model.c    this runtime: Model Exchange derivatives by Newton on the generated Jacobian,
 *                  events, value access, directional derivatives, FMU state;
 *   fmu_cs.c       Co-Simulation on the simulator's own IDA driver (ida_driver.c and its units, linked);
 * and one FMI layer, fmi3_api.c or fmi2_api.c.
 */
#ifndef COSIM_FMU_MODEL_H
#define COSIM_FMU_MODEL_H

#include <stddef.h>
#include "cosim_model.h"
#include "events.h"

/* ---- generated data (fmu_data.c) ---- */
extern const char fmu_token[];
extern const int fmu_n, fmu_n_states, fmu_n_params, fmu_n_modes, fmu_n_events, fmu_n_outputs, fmu_nnz;
extern const int fmu_n_inputs, fmu_n_vr, fmu_linsol, fmu_mu, fmu_ml;
extern const double fmu_p0[], fmu_nominal[], fmu_row_nominal[], fmu_id[], fmu_z0[];
extern const int fmu_mode0[], fmu_colptr[], fmu_rowidx[], fmu_state_index[];
extern const int fmu_ev_direction[], fmu_ev_action[], fmu_act_slot[], fmu_act_trans_start[];
extern const int fmu_act_trans_count[], fmu_trans_from[], fmu_trans_to[], fmu_act_reset[];
extern const int fmu_act_block[], fmu_act_chatter[], fmu_n_chatter;
extern const int fmu_n_time_events, fmu_te_action[];   /* scheduled events: time order */
extern const double fmu_te_time[];
extern const int fmu_input_slot[];
extern const int fmu_vr_kind[], fmu_vr_index[], fmu_vr_type[];
extern const double fmu_rtol, fmu_atol_fraction, fmu_first_step, fmu_min_step, fmu_max_step;
extern const double fmu_calc_init_dt, fmu_chatter_window;
extern const int fmu_max_order, fmu_max_nonlin_iters, fmu_max_conv_fails, fmu_chatter_warn;
extern const int fmu_chatter_max;
extern const long fmu_max_num_steps;
extern const double fmu_nonlin_conv_coef, fmu_newton_rate_floor;   /* the native driver's Newton test */
/* derived parameters from the user parameters, in slot order */
void fmu_derived(double *p);
/* d[i + n*k] = dF_i/du_k (u_k: input k, physical units), zeroed by the callee */
void fmu_dres_du(const cosim_ctx *c, double t, const double *y, const double *yp, double *d);
/* dy[k + no*j] = d out_k/dz_j, dyp[k + no*j] = d out_k/dz'_j, du[k + no*q] = d out_k/du_q */
void fmu_dout(const cosim_ctx *c, double t, const double *y, const double *yp, double *dy, double *dyp,
              double *du);

/* ---- value reference kinds ---- */
enum { VR_TIME = 0, VR_STATE = 1, VR_DER = 2, VR_ALG = 3, VR_OUTPUT = 4, VR_PARAM = 5, VR_INPUT = 6,
       VR_INDICATOR = 7, VR_CALC_PARAM = 8,
       VR_EVENT_COUNT = 9, VR_LAST_EVENT = 10 };

/* ---- value types (fmu_vr_type): the getter a value reference is read with ---- */
enum { VT_FLOAT = 0, VT_BOOLEAN = 1, VT_INTEGER = 2 };

/* ---- instance ---- */
typedef enum { FMU_ME = 0, FMU_CS = 1 } fmu_kind;
typedef enum { PH_INSTANTIATED, PH_INIT, PH_EVENT, PH_CONT, PH_STEP, PH_TERMINATED, PH_ERROR } fmu_phase;
enum { FMU_OK = 0, FMU_WARNING = 1, FMU_DISCARD = 2, FMU_ERROR = 3, FMU_FATAL = 4 };

typedef void (*fmu_log_fn)(void *inst, int status, const char *category, const char *message);

typedef struct fmu_inst {
  fmu_kind kind;
  fmu_phase phase;
  int logging;
  char name[128];
  fmu_log_fn log;           /* set by the FMI layer */
  void *api;                /* the FMI layer's own data (callbacks) */
  double t, t_start, t_stop;
  int stop_defined;
  double *p, *z, *zp, *g_ref, *g_max, *g, *out, *res, *jv, *J0, *M, *rhs, *seed_z, *dz, *dzp, *dres_du, *dy,
      *dyp, *du, *u_seed, *w_old;
  /* the globalised Newton (fmu_model.c, solve): the last converged point, the target's states, a backup */
  double *z_good, *zp_good, *z_aim, *z_back, *zp_back, t_good;
  int have_good, newton_row;
  long newton_rescues;      /* solves that needed a restart or the continuation (logged) */
  int *mode, *piv, *want, *hit, *found;
  int solved;               /* z, zp consistent with t, states, inputs, modes */
  int inputs_changed;       /* CS: an input moved since the last step */
  int state_taken;          /* CS: an FMU state was taken here: the next step restarts IDA from it */
  long n_events;
  int te_next;              /* next scheduled (time) event */
  double last_event;        /* time of the latest event that acted or was logged (none yet: the start time) */
  cosim_ctx ctx;
  cosim_event_table evt;    /* the generated event table (fmu_data.c) */
  cosim_interp ev;          /* its interpreter (events.c), on z, z', mode */
  char ev_message[256];
  void *cs;                 /* CS: the IDA driver's handle (fmu_cs.c) */
  double *cs_atol;
} fmu_inst;

#define FMU_PHASE_BIT(ph) (1u << (ph))
#define FMU_ANY_BUT_ERROR (FMU_PHASE_BIT(PH_INSTANTIATED) | FMU_PHASE_BIT(PH_INIT) | FMU_PHASE_BIT(PH_EVENT) | \
                           FMU_PHASE_BIT(PH_CONT) | FMU_PHASE_BIT(PH_STEP) | FMU_PHASE_BIT(PH_TERMINATED))
/* strict mode: 1 if m is an instance and its phase is in mask, else logs "f may not be called in ..." */
int fmu_allowed(fmu_inst *m, const char *f, unsigned mask);
/* logs "what: not available for <kind>" and returns 0 unless m is of that kind */
int fmu_kind_is(fmu_inst *m, fmu_kind kind, const char *what);

fmu_inst *fmu_new(fmu_kind kind, const char *name);
void fmu_free(fmu_inst *m);
void fmu_reset(fmu_inst *m);
void fmu_logf(fmu_inst *m, int status, const char *category, const char *fmt, ...);

int fmu_get_real(fmu_inst *m, const unsigned *vr, size_t nvr, double *value);
/* the Boolean (type VT_BOOLEAN: 0 or 1) or integer (VT_INTEGER) variables, each of that type */
int fmu_get_discrete(fmu_inst *m, int type, const char *getter, const unsigned *vr, size_t nvr, long long *value);
int fmu_set_real(fmu_inst *m, const unsigned *vr, size_t nvr, const double *value);
int fmu_enter_init(fmu_inst *m, double t_start, int stop_defined, double t_stop);
int fmu_exit_init(fmu_inst *m);
/* the event iteration: indicator crossings, then the time events due; the next time event, if any */
int fmu_update_discrete(fmu_inst *m, int *values_changed, int *next_defined, double *next_time);
int fmu_set_time(fmu_inst *m, double t);
int fmu_set_states(fmu_inst *m, const double *x, size_t nx);
int fmu_get_states(fmu_inst *m, double *x, size_t nx);
int fmu_get_derivatives(fmu_inst *m, double *dx, size_t nx);
int fmu_get_nominals(fmu_inst *m, double *nom, size_t nx);
int fmu_get_indicators(fmu_inst *m, double *g, size_t ng);
int fmu_directional(fmu_inst *m, const unsigned *unknown, size_t nu, const unsigned *known, size_t nk,
                    const double *seed, double *sens);
int fmu_do_step(fmu_inst *m, double t, double h);

/* FMU state: a versioned, self-describing byte layout */
typedef struct fmu_state fmu_state;
fmu_state *fmu_state_get(fmu_inst *m, fmu_state *reuse);
int fmu_state_set(fmu_inst *m, const fmu_state *s);
void fmu_state_free(fmu_state *s);
size_t fmu_state_size(void);
int fmu_state_serialize(const fmu_state *s, char *buf, size_t size);
fmu_state *fmu_state_deserialize(fmu_inst *m, const char *buf, size_t size);

/* fmu_cs.c */
int fmu_cs_start(fmu_inst *m);
int fmu_cs_step(fmu_inst *m, double t, double h);
/* fresh: also forget the event interpreter's history (chatter windows), as a restored state does */
int fmu_cs_restart(fmu_inst *m, int fresh);
void fmu_cs_free(fmu_inst *m);

#endif
