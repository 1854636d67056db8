/*
 * me_block.c -- an FMU as an external block of the DAE (cosim_block, cosim/solver/native/cosim_model.h).
 *
 * The native backend's path: the driver calls these functions through the block's function
 * pointers and they call the FMU's own binary through its FMI functions (FMI 2.0 or 3.0), so no
 * Python runs in the inner loop. The FMU is loaded and instantiated by cosim.fmi.importer.importer (through
 * fmpy, after cosim.fmi.importer.archive has checked it); this file receives the instance, the addresses of
 * the FMI functions and the value references.
 *
 * Model Exchange. The block's unknowns are x = [states (nx), outputs (nout), fmi-ls-dae algebraic
 * variables (nalg)], then its wired inputs (nin); its rows are
 *     xp_i - der_i(t, x, u) = 0,   z_j - s_j y_j(t, x, u) = 0,   r_k(t, x, a, u) = 0
 * (s_j: SI per FMU unit of output j; inputs are handed over as u / s). Its indicators are the
 * FMU's event indicators and one last constant slot whose action the driver applies at the FMU's
 * time events (next_time). After any event: enterEventMode, updateDiscreteStates to a fixed point
 * (at most max_iter rounds), enterContinuousTimeMode, the states re-read; the block always
 * reports a change, so the driver re-initialises IDA consistently.
 *
 * Co-Simulation. Unknowns: the outputs (nout) then the inputs; rows z_j - held_j = 0. At each
 * communication point t_k = t0 + k h the outputs computed by the step that ends there are applied
 * and the next step runs with the inputs sampled at t_k (held over the step).
 *
 * Typed variables (any FMI type but String, and discrete Float64): rows after the algebraic
 * variables, each read with its own getter -- a discrete one held between events (z - held), a
 * continuous Float32 re-read at every residual; typed inputs after the real inputs, each set with its
 * own setter, a discrete one that changes in continuous time set in event mode. An FMU that carries
 * nothing (no state, no typed or real output) has one row z - t. terminateSimulation: event_update
 * returns COSIM_BLOCK_TERMINATE (CS: at the end of the step that asked for it).
 *
 * Jacobian: from fmiGetDirectionalDerivative when the FMU provides it (one call per known:
 * states, algebraic variables, inputs); otherwise the block has none and the driver takes finite
 * differences over the block's dependencies.
 */
#include <float.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cosim_model.h"
#include "fmi2FunctionTypes.h"
#include "fmi3FunctionTypes.h"

enum {
  F_RESET, F_ENTER_INIT, F_EXIT_INIT, F_SETUP, F_SET_REAL, F_GET_REAL, F_SET_INT, F_SET_BOOL,
  F_SET_TIME, F_SET_X, F_GET_X, F_GET_DX, F_GET_Z, F_ENTER_EVENT, F_UPDATE, F_ENTER_CT, F_DD,
  F_DOSTEP, F_BSTATUS, N_FN
};

typedef void (*fmu_fn)(void);   /* any FMI function; cast to its own type at the call */

/* the type codes of typed variables (cosim.fmi.importer.component.TYPE_CODES): FMI 3's types;
   FMI 2's Real, Integer (and Enumeration) and Boolean are T_F64, T_I32 and T_BOOL */
enum { T_F64, T_F32, T_I8, T_U8, T_I16, T_U16, T_I32, T_U32, T_I64, T_U64, T_BOOL, N_TYPES };

/* what cosim.fmi.importer.importer hands over (arrays are copied) */
typedef struct {
  int version, cs;
  void *inst;
  fmu_fn fn[N_FN];
  int nx, nout, nalg, nin, nz, has_dd, max_iter;
  const unsigned *vr_x, *vr_der, *vr_out, *vr_alg, *vr_res, *vr_in;
  const double *scale;   /* SI per FMU unit of every dependency: states, outputs, algebraics, inputs */
  int n_hold; const unsigned *vr_hold; const double *hold;     /* unwired inputs: held values */
  int n_preal; const unsigned *vr_preal; const double *preal;  /* parameters (before init) */
  int n_pint; const unsigned *vr_pint; const int *pint;
  int n_pbool; const unsigned *vr_pbool; const int *pbool;
  int tol_defined; double tol, h;
  /* without directional derivatives: finite differences over the declared dependencies only --
     mask (n_rows x n_dep, column-major) 1 where ModelStructure lets an entry be nonzero; typical[d]
     the magnitude (SI) that scales dependency d's perturbation */
  const int *mask; const double *typical;
  const char *const *out_names;   /* the outputs' names, for messages */
  /* typed outputs (rows after the algebraic variables) and inputs (after the real inputs): any FMI
     type but String; a discrete one (disc = 1) is held between events, a discrete input is set in
     event mode (Model Exchange) */
  int ntout, ntin;
  const unsigned *vr_tout, *vr_tin;
  const int *tout_type, *tout_disc, *tin_type, *tin_disc;
  fmu_fn get_t[N_TYPES], set_t[N_TYPES];   /* getter and setter per type (NULL: not needed) */
  int stop_defined; double t_stop;         /* the experiment's stop time, for the FMU's setup */
  int time_row;   /* 1: an FMU the DAE carries nothing of has one row z - t (its time), last */
  /* where the index of the FMI function in progress is written before each call (a worker's shared
     memory: its parent names the call a crash happened in); NULL: the block's own word */
  int *trace;
} fmu_config;

/* the FMI function i of the table, its index noted first (typed getters N_FN + type, setters
   N_FN + N_TYPES + type) */
#define FN(c, i) (*(c)->trace = (i), (c)->fn[i])

typedef struct {
  fmu_config c;
  unsigned *vr;       /* all value reference arrays, one allocation */
  double *d;          /* all double buffers, one allocation */
  int *pint, *pbool;
  double *xs, *dx, *y, *r, *sens, *held, *pending, *fx, *fxp, *f0;
  int *mask;
  /* what the FMU holds already: its time and inputs are set only when they change (IDA's Newton
     iterations repeat t; an atmosphere's pressure never changes) */
  double t_set, *u_set, *u_new;
  unsigned *vr_new;
  int u_known;
  unsigned *vr_unknown;
  double next_event;  /* absolute time of the FMU's next time event, INFINITY: none */
  double t0;
  long k;             /* CS: communication points passed */
  cosim_block *blk;   /* the struct handed to the driver, freed with the block */
  char message[256];
  /* typed variables: held outputs (SI), what the FMU holds of each typed input (FMU units) */
  unsigned *tvr;      /* vr_tout, vr_tin */
  int *tint;          /* tout_type, tout_disc, tin_type, tin_disc */
  double *tval;       /* t_held, t_pending, tin_set */
  double *t_held, *t_pending, *tin_set;
  int tin_known;
  int ct_mode;        /* ME: the FMU is in continuous-time mode (a discrete input needs event mode) */
  int term_pending;   /* CS: a step asked to terminate; the run ends at its end */
  int own_trace;      /* the trace word when the configuration gives none */
} fmu_block;

#define NR(c) ((c)->nx + (c)->nout + (c)->nalg + (c)->ntout + (c)->time_row)
#define ND(c) (NR(c) + (c)->nin + (c)->ntin)

#define BAD(s) ((s) > 1) /* Discard, Error, Fatal (and Pending) */

static int fail(fmu_block *B, const char *what, int status) {
  snprintf(B->message, sizeof(B->message), "%s returned status %d", what, status);
  return -1;
}

/* ---- thin version-independent calls ---- */
static int set_real(fmu_block *B, const unsigned *vr, int n, const double *v) {
  if (n == 0) return 0;
  if (B->c.version == 3)
    return ((fmi3SetFloat64TYPE *)FN(&B->c, F_SET_REAL))(B->c.inst, vr, (size_t)n, v, (size_t)n);
  return ((fmi2SetRealTYPE *)FN(&B->c, F_SET_REAL))(B->c.inst, vr, (size_t)n, v);
}

static int get_real(fmu_block *B, const unsigned *vr, int n, double *v) {
  if (n == 0) return 0;
  if (B->c.version == 3)
    return ((fmi3GetFloat64TYPE *)FN(&B->c, F_GET_REAL))(B->c.inst, vr, (size_t)n, v, (size_t)n);
  return ((fmi2GetRealTYPE *)FN(&B->c, F_GET_REAL))(B->c.inst, vr, (size_t)n, v);
}

static int set_time(fmu_block *B, double t) {
  if (B->c.version == 3) return ((fmi3SetTimeTYPE *)FN(&B->c, F_SET_TIME))(B->c.inst, t);
  return ((fmi2SetTimeTYPE *)FN(&B->c, F_SET_TIME))(B->c.inst, t);
}

static int set_states(fmu_block *B, const double *x) {
  int i;
  if (B->c.nx == 0) return 0;
  for (i = 0; i < B->c.nx; i++) B->xs[i] = x[i] / B->c.scale[i];
  if (B->c.version == 3)
    return ((fmi3SetContinuousStatesTYPE *)FN(&B->c, F_SET_X))(B->c.inst, B->xs, (size_t)B->c.nx);
  return ((fmi2SetContinuousStatesTYPE *)FN(&B->c, F_SET_X))(B->c.inst, B->xs, (size_t)B->c.nx);
}

static int get_states(fmu_block *B, double *x) {
  if (B->c.nx == 0) return 0;
  if (B->c.version == 3)
    return ((fmi3GetContinuousStatesTYPE *)FN(&B->c, F_GET_X))(B->c.inst, x, (size_t)B->c.nx);
  return ((fmi2GetContinuousStatesTYPE *)FN(&B->c, F_GET_X))(B->c.inst, x, (size_t)B->c.nx);
}

static int get_derivatives(fmu_block *B, double *dx) {
  if (B->c.nx == 0) return 0;
  if (B->c.version == 3)
    return ((fmi3GetContinuousStateDerivativesTYPE *)FN(&B->c, F_GET_DX))(B->c.inst, dx, (size_t)B->c.nx);
  return ((fmi2GetDerivativesTYPE *)FN(&B->c, F_GET_DX))(B->c.inst, dx, (size_t)B->c.nx);
}

/* one value of a typed variable (FMU units), as a double */
#define GET3(T, N) case T: { fmi3##N v = 0; s = ((fmi3Get##N##TYPE *)f)(c->inst, &vr, 1, &v, 1); *out = (double)v; break; }
static int get_typed(fmu_block *B, int type, unsigned vr, double *out) {
  const fmu_config *c = &B->c;
  fmu_fn f = type >= 0 && type < N_TYPES ? c->get_t[type] : NULL;
  int s = 3;
  if (!f) return 3;
  *c->trace = N_FN + type;
  if (c->version == 2) {
    if (type == T_F64) { fmi2Real v = 0; s = ((fmi2GetRealTYPE *)f)(c->inst, &vr, 1, &v); *out = v; }
    else if (type == T_BOOL) { fmi2Boolean v = 0; s = ((fmi2GetBooleanTYPE *)f)(c->inst, &vr, 1, &v); *out = v != 0; }
    else { fmi2Integer v = 0; s = ((fmi2GetIntegerTYPE *)f)(c->inst, &vr, 1, &v); *out = v; }
    return s;
  }
  switch (type) {
  GET3(T_F64, Float64) GET3(T_F32, Float32) GET3(T_I8, Int8) GET3(T_U8, UInt8) GET3(T_I16, Int16)
  GET3(T_U16, UInt16) GET3(T_I32, Int32) GET3(T_U32, UInt32) GET3(T_I64, Int64) GET3(T_U64, UInt64)
  case T_BOOL: { fmi3Boolean v = fmi3False; s = ((fmi3GetBooleanTYPE *)f)(c->inst, &vr, 1, &v, 1); *out = v != 0; break; }
  default: return 3;
  }
  return s;
}

/* a double in the range of an integer type (rounded; NaN is 0): never an undefined conversion */
static double clamp_int(double v, double lo, double hi) {
  v = nearbyint(v);
  if (!(v == v)) return 0.0;
  return v < lo ? lo : v > hi ? hi : v;
}

/* the value a typed variable takes for v (FMU units): integers rounded into range, Booleans v != 0
   after rounding, Float32 rounded to single precision */
static double typed_value(int type, double v) {
  switch (type) {
  case T_F32: return (double)(float)v;
  case T_I8: return clamp_int(v, -128.0, 127.0);
  case T_U8: return clamp_int(v, 0.0, 255.0);
  case T_I16: return clamp_int(v, -32768.0, 32767.0);
  case T_U16: return clamp_int(v, 0.0, 65535.0);
  case T_I32: return clamp_int(v, -2147483648.0, 2147483647.0);
  case T_U32: return clamp_int(v, 0.0, 4294967295.0);
  case T_I64: return clamp_int(v, -9223372036854775808.0, 9223372036854774784.0);
  case T_U64: return clamp_int(v, 0.0, 18446744073709549568.0);
  case T_BOOL: return clamp_int(v, -1.0, 1.0) != 0.0 ? 1.0 : 0.0;
  default: return v;
  }
}

#define SET3(T, N) case T: { fmi3##N w = (fmi3##N)v; s = ((fmi3Set##N##TYPE *)f)(c->inst, &vr, 1, &w, 1); break; }
/* set one typed variable to v (FMU units, already typed_value) with its own setter */
static int set_typed(fmu_block *B, int type, unsigned vr, double v) {
  const fmu_config *c = &B->c;
  fmu_fn f = type >= 0 && type < N_TYPES ? c->set_t[type] : NULL;
  int s = 3;
  if (!f) return 3;
  *c->trace = N_FN + N_TYPES + type;
  if (c->version == 2) {
    if (type == T_F64) { fmi2Real w = v; return ((fmi2SetRealTYPE *)f)(c->inst, &vr, 1, &w); }
    if (type == T_BOOL) { fmi2Boolean w = v != 0.0; return ((fmi2SetBooleanTYPE *)f)(c->inst, &vr, 1, &w); }
    { fmi2Integer w = (fmi2Integer)v; return ((fmi2SetIntegerTYPE *)f)(c->inst, &vr, 1, &w); }
  }
  switch (type) {
  SET3(T_F64, Float64) SET3(T_F32, Float32) SET3(T_I8, Int8) SET3(T_U8, UInt8) SET3(T_I16, Int16)
  SET3(T_U16, UInt16) SET3(T_I32, Int32) SET3(T_U32, UInt32) SET3(T_I64, Int64) SET3(T_U64, UInt64)
  case T_BOOL: { fmi3Boolean w = v != 0.0; s = ((fmi3SetBooleanTYPE *)f)(c->inst, &vr, 1, &w, 1); break; }
  default: return 3;
  }
  return s;
}

static int event_iteration(fmu_block *B);

static int enter_event_mode(fmu_block *B) {
  const fmu_config *c = &B->c;
  int s;
  if (c->version == 3) s = ((fmi3EnterEventModeTYPE *)FN(c, F_ENTER_EVENT))(c->inst);
  else s = ((fmi2EnterEventModeTYPE *)FN(c, F_ENTER_EVENT))(c->inst);
  if (BAD(s)) return fail(B, "enterEventMode", s);
  B->ct_mode = 0;
  return 0;
}

/* the typed inputs that changed; a discrete one that changes while a Model Exchange FMU is in
   continuous-time mode is set in event mode (FMI: discrete inputs change only at events), after
   which the event iteration runs and the FMU returns to continuous time */
static int set_typed_inputs(fmu_block *B, const double *x) {
  const fmu_config *c = &B->c;
  int j, s, off = NR(c) + c->nin, event = 0;
  for (j = 0; j < c->ntin; j++) {
    double u = typed_value(c->tin_type[j], x[off + j] / c->scale[off + j]);
    if (B->tin_known && u == B->tin_set[j]) continue;
    if (c->tin_disc[j] && B->ct_mode && !event) {
      if (enter_event_mode(B)) return -1;
      event = 1;
    }
    if (BAD(s = set_typed(B, c->tin_type[j], c->vr_tin[j], u))) {
      B->tin_known = 0;
      char what[160];
      snprintf(what, sizeof(what), "setting the input with value reference %u to %.17g", c->vr_tin[j], u);
      return fail(B, what, s);
    }
    B->tin_set[j] = u;
  }
  B->tin_known = 1;
  if (event && event_iteration(B)) return -1;
  return 0;
}

/* the FMU's inputs from the block's dependency values x (physical, SI); only those that changed */
static int set_inputs(fmu_block *B, const double *x) {
  const fmu_config *c = &B->c;
  int i, n = 0, s, off = NR(c);
  if (c->ntin && set_typed_inputs(B, x)) return 1000;
  for (i = 0; i < c->nin; i++) {
    double u = x[off + i] / c->scale[off + i];
    if (!B->u_known || u != B->u_set[i] || u != u) {
      B->vr_new[n] = c->vr_in[i];
      B->u_new[n++] = u;
      B->u_set[i] = u;
    }
  }
  s = set_real(B, B->vr_new, n, B->u_new);
  B->u_known = !BAD(s);
  return s;
}

/* set_inputs with its failure named: 0, or -1 with the message set */
static int inputs(fmu_block *B, const double *x) {
  int s = set_inputs(B, x);
  if (s == 1000) return -1;
  return BAD(s) ? fail(B, "setting the inputs", s) : 0;
}

static int set_algebraics(fmu_block *B, const double *x) {
  const fmu_config *c = &B->c;
  int i, off = c->nx + c->nout;
  for (i = 0; i < c->nalg; i++) B->r[i] = x[off + i] / c->scale[off + i];
  return set_real(B, c->vr_alg, c->nalg, B->r);
}

/* time, inputs, states and algebraic variables of a point */
static int set_point(fmu_block *B, double t, const double *x) {
  int s;
  if (t != B->t_set) {
    if (BAD(s = set_time(B, t))) { B->t_set = NAN; return fail(B, "setTime", s); }
    B->t_set = t;
  }
  if (inputs(B, x)) return -1;
  if (BAD(s = set_states(B, x))) return fail(B, "setContinuousStates", s);
  if (BAD(s = set_algebraics(B, x))) return fail(B, "setting the algebraic variables", s);
  return 0;
}

/* event iteration to a fixed point; leaves the FMU in continuous-time mode (ME) */
static int event_iteration(fmu_block *B) {
  const fmu_config *c = &B->c;
  int it, s;
  for (it = 0; it < c->max_iter; it++) {
    int need, term, defined;
    double tnext;
    if (c->version == 3) {
      fmi3Boolean a = fmi3False, b = fmi3False, nc = fmi3False, vc = fmi3False, d = fmi3False;
      fmi3Float64 tn = 0.0;
      s = ((fmi3UpdateDiscreteStatesTYPE *)FN(c, F_UPDATE))(c->inst, &a, &b, &nc, &vc, &d, &tn);
      need = a; term = b; defined = d; tnext = tn;
    } else {
      fmi2EventInfo info;
      memset(&info, 0, sizeof(info));
      s = ((fmi2NewDiscreteStatesTYPE *)FN(c, F_UPDATE))(c->inst, &info);
      need = info.newDiscreteStatesNeeded; term = info.terminateSimulation;
      defined = info.nextEventTimeDefined; tnext = info.nextEventTime;
    }
    if (BAD(s)) return fail(B, "updateDiscreteStates", s);
    B->next_event = defined ? tnext : INFINITY;
    if (term || !need) {   /* the FMU ends the run here (2: event_update returns COSIM_BLOCK_TERMINATE) */
      if (c->version == 3) s = ((fmi3EnterContinuousTimeModeTYPE *)FN(c, F_ENTER_CT))(c->inst);
      else s = ((fmi2EnterContinuousTimeModeTYPE *)FN(c, F_ENTER_CT))(c->inst);
      if (BAD(s)) return fail(B, "enterContinuousTimeMode", s);
      B->ct_mode = 1;   /* after terminate too: the last row's consistent initialisation evaluates the FMU */
      if (!term) return 0;
      snprintf(B->message, sizeof(B->message), "the FMU asked to terminate the simulation at t=%.17g "
               "(terminateSimulation)", B->t_set == B->t_set ? B->t_set : B->t0);
      return 2;
    }
  }
  snprintf(B->message, sizeof(B->message), "the event iteration did not reach a fixed point in %d rounds",
           c->max_iter);
  return -1;
}

/* an output that is not a number cannot be an unknown of the DAE */
static int check_outputs(fmu_block *B, const double *y) {
  const fmu_config *c = &B->c;
  int j;
  for (j = 0; j < c->nout; j++)
    if (!isfinite(y[j])) {
      snprintf(B->message, sizeof(B->message), "FMU output '%.80s' is %g: leave it out of the DAE with "
               "outputs = [...]", c->out_names && c->out_names[j] ? c->out_names[j] : "?", y[j]);
      return -1;
    }
  return 0;
}

/* the typed outputs (SI) into held[] and their unknowns in x */
static int read_typed(fmu_block *B, double *held, double *x) {
  const fmu_config *c = &B->c;
  int j, s, off = c->nx + c->nout + c->nalg;
  for (j = 0; j < c->ntout; j++) {
    double v = 0.0;
    if (BAD(s = get_typed(B, c->tout_type[j], c->vr_tout[j], &v))) return fail(B, "getting a typed output", s);
    if (!isfinite(v)) {
      snprintf(B->message, sizeof(B->message), "FMU output with value reference %u is %g", c->vr_tout[j], v);
      return -1;
    }
    held[j] = c->scale[off + j] * v;
    if (x) x[off + j] = held[j];
  }
  return 0;
}

/* states and outputs into the block's unknowns after initialisation or an event */
static int read_back(fmu_block *B, double *x) {
  const fmu_config *c = &B->c;
  int j, s;
  if (BAD(s = get_states(B, B->xs))) return fail(B, "getContinuousStates", s);
  for (j = 0; j < c->nx; j++) x[j] = c->scale[j] * B->xs[j];
  if (BAD(s = get_real(B, c->vr_out, c->nout, B->y))) return fail(B, "getting the outputs", s);
  if (check_outputs(B, B->y)) return -1;
  for (j = 0; j < c->nout; j++) x[c->nx + j] = c->scale[c->nx + j] * B->y[j];
  return read_typed(B, B->t_held, x);
}

/* the typed outputs' rows: z - held for a discrete one, z - s y(t, x, u) for a continuous one */
static int typed_rows(fmu_block *B, const double *x, double *res) {
  const fmu_config *c = &B->c;
  int j, s, off = c->nx + c->nout + c->nalg;
  for (j = 0; j < c->ntout; j++) {
    double v = 0.0;
    if (c->tout_disc[j]) { res[off + j] = x[off + j] - B->t_held[j]; continue; }
    if (BAD(s = get_typed(B, c->tout_type[j], c->vr_tout[j], &v))) return fail(B, "getting a typed output", s);
    res[off + j] = x[off + j] - c->scale[off + j] * v;
  }
  return 0;
}

/* ---- block functions ---- */
static int residual(void *self, double t, const double *x, const double *xp, double *res) {
  fmu_block *B = (fmu_block *)self;
  const fmu_config *c = &B->c;
  int i, s;
  if (c->cs) {
    for (i = 0; i < c->nout; i++) res[i] = x[i] - B->held[i];
    for (i = 0; i < c->ntout; i++) res[c->nout + i] = x[c->nout + i] - B->t_held[i];
    if (c->time_row) res[NR(c) - 1] = x[NR(c) - 1] - t;
    return 0;
  }
  if (set_point(B, t, x)) return -1;
  if (BAD(s = get_derivatives(B, B->dx))) return fail(B, "getDerivatives", s);
  if (BAD(s = get_real(B, c->vr_out, c->nout, B->y))) return fail(B, "getting the outputs", s);
  if (check_outputs(B, B->y)) return -1;
  if (BAD(s = get_real(B, c->vr_res, c->nalg, B->r))) return fail(B, "getting the residuals", s);
  for (i = 0; i < c->nx; i++) res[i] = xp[i] - c->scale[i] * B->dx[i];
  for (i = 0; i < c->nout; i++) res[c->nx + i] = x[c->nx + i] - c->scale[c->nx + i] * B->y[i];
  for (i = 0; i < c->nalg; i++) res[c->nx + c->nout + i] = B->r[i];
  if (c->time_row) res[NR(c) - 1] = x[NR(c) - 1] - t;
  return typed_rows(B, x, res);
}

static int directional(fmu_block *B, const unsigned *known, int nu, double *sens) {
  const fmu_config *c = &B->c;
  double one = 1.0;
  if (c->version == 3)
    return ((fmi3GetDirectionalDerivativeTYPE *)FN(c, F_DD))(c->inst, B->vr_unknown, (size_t)nu, known, 1,
                                                             &one, 1, sens, (size_t)nu);
  return ((fmi2GetDirectionalDerivativeTYPE *)FN(c, F_DD))(c->inst, B->vr_unknown, (size_t)nu, known, 1,
                                                          &one, sens);
}

static int fd_jacobian(fmu_block *B, double t, const double *x, const double *xp, double cj, double *J);

static int jacobian(void *self, double t, const double *x, const double *xp, double cj, double *J) {
  fmu_block *B = (fmu_block *)self;
  const fmu_config *c = &B->c;
  int nr = NR(c), nd = ND(c), nu = c->nx + c->nout + c->nalg, d, k, s;
  memset(J, 0, sizeof(double) * (size_t)nr * (size_t)nd);
  if (c->cs) {
    for (k = 0; k < nr; k++) J[k + nr * k] = 1.0;
    return 0;
  }
  if (!c->has_dd) return fd_jacobian(B, t, x, xp, cj, J);
  if (set_point(B, t, x)) return -1;
  for (d = 0; d < nd; d++) {
    const unsigned *known;
    double inv = 1.0 / c->scale[d];
    double *col = J + (size_t)nr * d;
    if (d < c->nx) known = c->vr_x + d;
    else if (d < c->nx + c->nout) { col[d] = 1.0; continue; }   /* z_j: identity only */
    else if (d < nu) known = c->vr_alg + (d - c->nx - c->nout);
    else if (d < nr) { col[d] = 1.0; continue; }   /* a typed output: identity (its sensitivities are not asked) */
    else if (d < nr + c->nin) known = c->vr_in + (d - nr);
    else continue;                                 /* a typed input: discrete, or Float32 (not asked) */
    if (BAD(s = directional(B, known, nu, B->sens))) return fail(B, "getDirectionalDerivative", s);
    for (k = 0; k < c->nx; k++) col[k] = -c->scale[k] * B->sens[k] * inv;
    for (k = 0; k < c->nout; k++) col[c->nx + k] = -c->scale[c->nx + k] * B->sens[c->nx + k] * inv;
    for (k = 0; k < c->nalg; k++) col[c->nx + c->nout + k] = B->sens[c->nx + c->nout + k] * inv;
    if (d < c->nx) col[d] += cj;
  }
  return 0;
}

/* finite differences over the declared dependencies: perturbing x_d by dx and xp_d by cj dx gives
   dF/dx_d + cj dF/dxp_d in one residual per column; undeclared entries are exact zeros and a column
   no row depends on costs nothing */
static int fd_jacobian(fmu_block *B, double t, const double *x, const double *xp, double cj, double *J) {
  const fmu_config *c = &B->c;
  int nr = NR(c), nd = ND(c), d, k;
  memcpy(B->fx, x, sizeof(double) * (size_t)nd);
  memcpy(B->fxp, xp, sizeof(double) * (size_t)nd);
  if (residual(B, t, x, xp, B->f0)) return -1;
  for (d = 0; d < nd; d++) {
    double *col = J + (size_t)nr * d;
    const int *m = B->mask + (size_t)nr * d;
    double scale, step;
    int any = 0;
    for (k = 0; k < nr; k++) any |= m[k];
    if (!any) { memset(col, 0, sizeof(double) * (size_t)nr); continue; }
    scale = fabs(x[d]) > c->typical[d] ? fabs(x[d]) : c->typical[d];
    step = sqrt(DBL_EPSILON) * scale;
    B->fx[d] = x[d] + step;
    B->fxp[d] = xp[d] + cj * step;
    if (residual(B, t, B->fx, B->fxp, col)) return -1;
    for (k = 0; k < nr; k++) col[k] = m[k] ? (col[k] - B->f0[k]) / step : 0.0;
    B->fx[d] = x[d];
    B->fxp[d] = xp[d];
  }
  return 0;
}

static int events(void *self, double t, const double *x, const double *xp, double *g) {
  fmu_block *B = (fmu_block *)self;
  const fmu_config *c = &B->c;
  int s;
  (void)xp;
  g[c->nz] = 1.0;   /* the time-event slot never crosses zero */
  if (c->nz == 0) return 0;
  if (set_point(B, t, x)) return -1;
  if (c->version == 3) s = ((fmi3GetEventIndicatorsTYPE *)FN(c, F_GET_Z))(c->inst, g, (size_t)c->nz);
  else s = ((fmi2GetEventIndicatorsTYPE *)FN(c, F_GET_Z))(c->inst, g, (size_t)c->nz);
  if (BAD(s)) return fail(B, "getEventIndicators", s);
  return 0;
}

/* CS: the step [t, t + h] with the inputs sampled now; its outputs become pending */
static int cs_step(fmu_block *B, double t, const double *x) {
  const fmu_config *c = &B->c;
  int s, j;
  if (inputs(B, x)) return -1;
  if (c->version == 3) {
    fmi3Boolean ev = fmi3False, term = fmi3False, early = fmi3False;
    fmi3Float64 last = 0.0;
    s = ((fmi3DoStepTYPE *)FN(c, F_DOSTEP))(c->inst, t, c->h, fmi3True, &ev, &term, &early, &last);
    if (!BAD(s) && term) {   /* the run ends when this step does */
      snprintf(B->message, sizeof(B->message), "the FMU asked to terminate the simulation in doStep from "
               "t=%.17g (terminateSimulation)", t);
      B->term_pending = 1;
    } else if (!BAD(s) && early) {
      snprintf(B->message, sizeof(B->message), "doStep at t=%.17g returned early (not supported)", t);
      return -1;
    }
  } else {
    s = ((fmi2DoStepTYPE *)FN(c, F_DOSTEP))(c->inst, t, c->h, fmi2True);
    if (s == fmi2Discard && FN(c, F_BSTATUS)) {   /* FMI 2: Discard, and fmi2Terminated says if it ends the run */
      fmi2Boolean term = fmi2False;
      if (((fmi2GetBooleanStatusTYPE *)FN(c, F_BSTATUS))(c->inst, fmi2Terminated, &term) == fmi2OK && term) {
        snprintf(B->message, sizeof(B->message), "the FMU asked to terminate the simulation in doStep from "
                 "t=%.17g (fmi2Terminated)", t);
        B->term_pending = 1;
        s = fmi2OK;
      }
    }
  }
  if (BAD(s)) return fail(B, "doStep", s);
  if (BAD(s = get_real(B, c->vr_out, c->nout, B->pending))) return fail(B, "getting the outputs", s);
  if (check_outputs(B, B->pending)) return -1;
  for (j = 0; j < c->nout; j++) B->pending[j] *= c->scale[j];
  return read_typed(B, B->t_pending, NULL);
}

static int event_update(void *self, double t, double *x, int *changed) {
  fmu_block *B = (fmu_block *)self;
  const fmu_config *c = &B->c;
  int s, j;
  if (c->cs) {
    memcpy(B->held, B->pending, sizeof(double) * (size_t)c->nout);
    for (j = 0; j < c->nout; j++) x[j] = B->held[j];
    for (j = 0; j < c->ntout; j++) x[c->nout + j] = B->t_held[j] = B->t_pending[j];
    B->k++;
    *changed = 1;
    if (B->term_pending) return COSIM_BLOCK_TERMINATE;   /* the step that asked for it has ended */
    return cs_step(B, t, x) ? -1 : 0;
  }
  if (set_point(B, t, x)) return -1;
  if (enter_event_mode(B)) return -1;
  if ((s = event_iteration(B)) < 0) return -1;
  if (read_back(B, x)) return -1;
  *changed = 1;   /* always: IDA restarts consistently after every FMU event */
  return s == 2 ? COSIM_BLOCK_TERMINATE : 0;
}

static double next_time(void *self, double t) {
  fmu_block *B = (fmu_block *)self;
  double tn = B->c.cs ? B->t0 + (double)(B->k + 1) * B->c.h : B->next_event;
  return tn > t ? tn : INFINITY;
}

static int set_parameters(fmu_block *B) {
  const fmu_config *c = &B->c;
  int s, i;
  if (BAD(s = set_real(B, c->vr_preal, c->n_preal, c->preal))) return fail(B, "setting real parameters", s);
  if (c->n_pint) {
    if (c->version == 3) {
      fmi3Int32 *v = (fmi3Int32 *)malloc(sizeof(fmi3Int32) * (size_t)c->n_pint);
      if (!v) return fail(B, "malloc", -1);
      for (i = 0; i < c->n_pint; i++) v[i] = c->pint[i];
      s = ((fmi3SetInt32TYPE *)FN(c, F_SET_INT))(c->inst, c->vr_pint, (size_t)c->n_pint, v, (size_t)c->n_pint);
      free(v);
    } else {
      s = ((fmi2SetIntegerTYPE *)FN(c, F_SET_INT))(c->inst, c->vr_pint, (size_t)c->n_pint, c->pint);
    }
    if (BAD(s)) return fail(B, "setting integer parameters", s);
  }
  if (c->n_pbool) {
    if (c->version == 3) {
      fmi3Boolean *v = (fmi3Boolean *)malloc(sizeof(fmi3Boolean) * (size_t)c->n_pbool);
      if (!v) return fail(B, "malloc", -1);
      for (i = 0; i < c->n_pbool; i++) v[i] = c->pbool[i] != 0;
      s = ((fmi3SetBooleanTYPE *)FN(c, F_SET_BOOL))(c->inst, c->vr_pbool, (size_t)c->n_pbool, v, (size_t)c->n_pbool);
      free(v);
    } else {
      s = ((fmi2SetBooleanTYPE *)FN(c, F_SET_BOOL))(c->inst, c->vr_pbool, (size_t)c->n_pbool, c->pbool);
    }
    if (BAD(s)) return fail(B, "setting Boolean parameters", s);
  }
  return 0;
}

/* CS after initialisation: the outputs at t0 held, the first step run */
static int start_cs(fmu_block *B, double t0, double *x) {
  const fmu_config *c = &B->c;
  int s, j;
  if (BAD(s = get_real(B, c->vr_out, c->nout, B->held))) return fail(B, "getting the outputs", s);
  if (check_outputs(B, B->held)) return -1;
  for (j = 0; j < c->nout; j++) x[j] = B->held[j] *= c->scale[j];
  if (read_typed(B, B->t_held, NULL)) return -1;
  for (j = 0; j < c->ntout; j++) x[c->nout + j] = B->t_held[j];
  return cs_step(B, t0, x);
}

/* every start and restart: reset, parameters, initialisation, event iteration, states read back */
static int start(void *self, double t0, double *x, int *changed) {
  fmu_block *B = (fmu_block *)self;
  const fmu_config *c = &B->c;
  int s;
  B->t0 = t0;
  B->k = 0;
  B->next_event = INFINITY;
  B->t_set = NAN;      /* reset: the FMU holds nothing we set */
  B->u_known = 0;
  B->tin_known = 0;
  B->ct_mode = 0;
  B->term_pending = 0;
  if (c->version == 3) s = ((fmi3ResetTYPE *)FN(c, F_RESET))(c->inst);
  else s = ((fmi2ResetTYPE *)FN(c, F_RESET))(c->inst);
  if (BAD(s)) return fail(B, "reset", s);
  if (set_parameters(B)) return -1;
  if (BAD(s = set_real(B, c->vr_hold, c->n_hold, c->hold))) return fail(B, "setting the unwired inputs", s);
  if (c->version == 3) {
    s = ((fmi3EnterInitializationModeTYPE *)FN(c, F_ENTER_INIT))(c->inst, c->tol_defined ? fmi3True : fmi3False,
                                                                c->tol, t0, c->stop_defined ? fmi3True : fmi3False,
                                                                c->t_stop);
  } else {
    s = ((fmi2SetupExperimentTYPE *)FN(c, F_SETUP))(c->inst, c->tol_defined ? fmi2True : fmi2False, c->tol, t0,
                                                    c->stop_defined ? fmi2True : fmi2False, c->t_stop);
    if (BAD(s)) return fail(B, "setupExperiment", s);
    s = ((fmi2EnterInitializationModeTYPE *)FN(c, F_ENTER_INIT))(c->inst);
  }
  if (BAD(s)) return fail(B, "enterInitializationMode", s);
  if (inputs(B, x)) return -1;
  if (!c->cs && c->nalg && BAD(s = set_algebraics(B, x)))
    return fail(B, "setting the algebraic variables", s);
  if (c->version == 3) s = ((fmi3ExitInitializationModeTYPE *)FN(c, F_EXIT_INIT))(c->inst);
  else s = ((fmi2ExitInitializationModeTYPE *)FN(c, F_EXIT_INIT))(c->inst);
  if (BAD(s)) return fail(B, "exitInitializationMode", s);
  if (c->time_row) x[NR(c) - 1] = t0;
  if (c->cs ? start_cs(B, t0, x) : (event_iteration(B) || read_back(B, x))) return -1;
  *changed = 1;
  return 0;
}

static void destroy(void *self) {
  fmu_block *B = (fmu_block *)self;
  if (!B) return;
  free(B->vr); free(B->d); free(B->pint); free(B->pbool); free(B->mask); free(B->vr_new);
  free(B->tvr); free(B->tint); free(B->tval);
  free(B->blk);
  free(B);
}

int cosim_fmu_sizeof_block(void) { return (int)sizeof(cosim_block); }

static const char *message(void *self) { return ((const fmu_block *)self)->message; }

static unsigned *take_vr(unsigned **cur, const unsigned *src, int n) {
  unsigned *out = *cur;
  if (n > 0) memcpy(out, src, sizeof(unsigned) * (size_t)n);
  *cur += n;
  return out;
}

static double *take_d(double **cur, const double *src, int n) {
  double *out = *cur;
  if (n > 0 && src) memcpy(out, src, sizeof(double) * (size_t)n);
  *cur += n > 0 ? n : 0;
  return out;
}

/* whether the FMI function i is needed by a block of this configuration */
static int fn_needed(const fmu_config *cfg, int i) {
  switch (i) {
  case F_SETUP: return cfg->version == 2;
  case F_DD: return cfg->has_dd && !cfg->cs;
  case F_DOSTEP: return cfg->cs;
  case F_BSTATUS: return 0;   /* optional: FMI 2 CS says with it why a step was discarded */
  case F_SET_TIME: case F_SET_X: case F_GET_X: case F_GET_DX: case F_GET_Z: case F_UPDATE:
  case F_ENTER_CT: return !cfg->cs;
  case F_SET_INT: return cfg->n_pint > 0;
  case F_SET_BOOL: return cfg->n_pbool > 0;
  case F_ENTER_EVENT: return !cfg->cs;
  default: return 1;
  }
}

/* the typed variables' codes are known and their getters and setters given */
static int typed_valid(const fmu_config *cfg) {
  int i;
  if (cfg->ntout < 0 || cfg->ntin < 0 || (cfg->time_row != 0 && cfg->time_row != 1)) return 0;
  for (i = 0; i < cfg->ntout; i++)
    if (cfg->tout_type[i] < 0 || cfg->tout_type[i] >= N_TYPES || !cfg->get_t[cfg->tout_type[i]]) return 0;
  for (i = 0; i < cfg->ntin; i++)
    if (cfg->tin_type[i] < 0 || cfg->tin_type[i] >= N_TYPES || !cfg->set_t[cfg->tin_type[i]]) return 0;
  return 1;
}

static int config_valid(const fmu_config *cfg) {
  int i;
  if (!cfg || (cfg->version != 2 && cfg->version != 3) || cfg->nx < 0 || cfg->nout < 0 || cfg->nalg < 0 ||
      cfg->nin < 0 || cfg->nz < 0 || cfg->max_iter < 1 || (cfg->cs && (cfg->nx || cfg->nalg || cfg->nz)) ||
      (cfg->cs && !(cfg->h > 0.0)))
    return 0;
  for (i = 0; i < N_FN; i++)
    if (fn_needed(cfg, i) && !cfg->fn[i]) return 0;
  return typed_valid(cfg);
}

/* the value references, copied into one allocation */
static void copy_vrs(fmu_block *B, const fmu_config *cfg) {
  fmu_config *c = &B->c;
  unsigned *vcur = B->vr;
  c->vr_x = take_vr(&vcur, cfg->vr_x, c->nx);
  c->vr_der = take_vr(&vcur, cfg->vr_der, c->nx);
  c->vr_out = take_vr(&vcur, cfg->vr_out, c->nout);
  c->vr_alg = take_vr(&vcur, cfg->vr_alg, c->nalg);
  c->vr_res = take_vr(&vcur, cfg->vr_res, c->nalg);
  c->vr_in = take_vr(&vcur, cfg->vr_in, c->nin);
  c->vr_hold = take_vr(&vcur, cfg->vr_hold, c->n_hold);
  c->vr_preal = take_vr(&vcur, cfg->vr_preal, c->n_preal);
  c->vr_pint = take_vr(&vcur, cfg->vr_pint, c->n_pint);
  c->vr_pbool = take_vr(&vcur, cfg->vr_pbool, c->n_pbool);
  B->vr_unknown = vcur;   /* [der, out, res] */
  take_vr(&vcur, cfg->vr_der, c->nx);
  take_vr(&vcur, cfg->vr_out, c->nout);
  take_vr(&vcur, cfg->vr_res, c->nalg);
}

/* the configuration's values and the block's scratch, carved from one allocation */
static void copy_values(fmu_block *B, const fmu_config *cfg, int nr) {
  fmu_config *c = &B->c;
  double *dcur = B->d;
  c->scale = take_d(&dcur, cfg->scale, ND(c));
  c->hold = take_d(&dcur, cfg->hold, c->n_hold);
  c->preal = take_d(&dcur, cfg->preal, c->n_preal);
  if (c->n_pint) memcpy(B->pint, cfg->pint, sizeof(int) * (size_t)c->n_pint);
  if (c->n_pbool) memcpy(B->pbool, cfg->pbool, sizeof(int) * (size_t)c->n_pbool);
  c->pint = B->pint;
  c->pbool = B->pbool;
  B->xs = take_d(&dcur, NULL, c->nx);
  B->dx = take_d(&dcur, NULL, c->nx);
  B->y = take_d(&dcur, NULL, c->nout);
  B->r = take_d(&dcur, NULL, c->nalg);
  B->sens = take_d(&dcur, NULL, nr + 1);
  B->held = take_d(&dcur, NULL, c->nout);
  B->pending = take_d(&dcur, NULL, c->nout);
  B->fx = take_d(&dcur, NULL, ND(c));
  B->fxp = take_d(&dcur, NULL, ND(c));
  B->f0 = take_d(&dcur, NULL, nr);
  B->u_set = take_d(&dcur, NULL, c->nin);
  B->u_new = take_d(&dcur, NULL, c->nin);
  c->typical = take_d(&dcur, cfg->typical, ND(c));
}

/* the finite-difference mask (all entries when none is given); 0 on success */
static int copy_mask(fmu_block *B, const fmu_config *cfg, int nr) {
  fmu_config *c = &B->c;
  int i;
  B->mask = (int *)calloc((size_t)nr * (size_t)ND(c) + 1, sizeof(int));
  if (!B->mask) return -1;
  if (cfg->mask) memcpy(B->mask, cfg->mask, sizeof(int) * (size_t)nr * (size_t)ND(c));
  else for (i = 0; i < nr * ND(c); i++) B->mask[i] = 1;
  c->mask = B->mask;
  return 0;
}

/* the typed variables' references, types and flags, and their buffers; 0 on success */
static int copy_typed(fmu_block *B, const fmu_config *cfg) {
  fmu_config *c = &B->c;
  int no = c->ntout, ni = c->ntin;
  B->tvr = (unsigned *)calloc((size_t)(no + ni + 1), sizeof(unsigned));
  B->tint = (int *)calloc((size_t)(2 * no + 2 * ni + 1), sizeof(int));
  B->tval = (double *)calloc((size_t)(2 * no + ni + 1), sizeof(double));
  if (!B->tvr || !B->tint || !B->tval) return -1;
  if (no) {
    memcpy(B->tvr, cfg->vr_tout, sizeof(unsigned) * (size_t)no);
    memcpy(B->tint, cfg->tout_type, sizeof(int) * (size_t)no);
    memcpy(B->tint + no, cfg->tout_disc, sizeof(int) * (size_t)no);
  }
  if (ni) {
    memcpy(B->tvr + no, cfg->vr_tin, sizeof(unsigned) * (size_t)ni);
    memcpy(B->tint + 2 * no, cfg->tin_type, sizeof(int) * (size_t)ni);
    memcpy(B->tint + 2 * no + ni, cfg->tin_disc, sizeof(int) * (size_t)ni);
  }
  c->vr_tout = B->tvr; c->vr_tin = B->tvr + no;
  c->tout_type = B->tint; c->tout_disc = B->tint + no;
  c->tin_type = B->tint + 2 * no; c->tin_disc = B->tint + 2 * no + ni;
  B->t_held = B->tval; B->t_pending = B->tval + no; B->tin_set = B->tval + 2 * no;
  return 0;
}

/* the block's arrays; 0 on success (else the caller destroys it) */
static int block_fill(fmu_block *B, const fmu_config *cfg) {
  fmu_config *c = &B->c;
  int nr = NR(c), i;
  int nvr = 3 * c->nx + 2 * c->nout + 3 * c->nalg + c->nin + c->n_hold + c->n_preal + c->n_pint + c->n_pbool;
  int nd = 5 * ND(c) + 4 * c->nin + 2 * c->nout + 2 * c->nx + c->n_hold + c->n_preal + c->nx + c->nout + c->nalg + 2 * (nr + 1) + 2 * c->nout;
  B->vr = (unsigned *)calloc((size_t)(nvr + 1), sizeof(unsigned));
  B->d = (double *)calloc((size_t)(nd + 1), sizeof(double));
  B->pint = (int *)calloc((size_t)(c->n_pint + 1), sizeof(int));
  B->pbool = (int *)calloc((size_t)(c->n_pbool + 1), sizeof(int));
  if (!B->vr || !B->d || !B->pint || !B->pbool) return -1;
  copy_vrs(B, cfg);
  copy_values(B, cfg, nr);
  B->vr_new = (unsigned *)calloc((size_t)c->nin + 1, sizeof(unsigned));
  if (!B->vr_new) return -1;
  B->t_set = NAN;
  if (copy_mask(B, cfg, nr) != 0) return -1;
  if (copy_typed(B, cfg) != 0) return -1;
  for (i = 0; i < ND(c); i++) if (!(c->typical[i] > 0.0)) return -1;
  for (i = 0; i < ND(c); i++) if (!(c->scale[i] != 0.0)) return -1;
  B->next_event = INFINITY;
  return 0;
}

/* the struct the driver calls through */
static void block_interface(fmu_block *B, cosim_block *blk) {
  const fmu_config *c = &B->c;
  int nr = NR(c);
  B->blk = blk;
  blk->self = B;
  blk->n_rows = nr;
  blk->n_dep = ND(c);
  blk->n_ev = c->nz + 1;
  blk->residual = residual;
  blk->jacobian = jacobian;
  blk->events = events;
  blk->event_update = event_update;
  blk->free = destroy;
  blk->next_time = next_time;
  blk->start = start;
  blk->quiet_next_time = c->cs;   /* communication points are not events worth a log entry */
  blk->message = message;
}

cosim_block *cosim_fmu_block_create(const fmu_config *cfg) {
  cosim_block *blk;
  fmu_block *B;
  if (!config_valid(cfg)) return NULL;
  blk = (cosim_block *)calloc(1, sizeof(cosim_block));
  B = (fmu_block *)calloc(1, sizeof(fmu_block));
  if (!blk || !B) { free(blk); free(B); return NULL; }
  B->c = *cfg;
  if (!B->c.trace) B->c.trace = &B->own_trace;
  if (block_fill(B, cfg) != 0) { destroy(B); free(blk); return NULL; }
  block_interface(B, blk);
  return blk;
}
