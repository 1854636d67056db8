/*
 * frame.h -- the FMI 2.0 / 3.0 layer of the test FMUs (written for cosim's tests).
 *
 * A model file defines its sizes and model_* functions, then includes this file, which implements
 * the FMI API on top of them (FMI_VERSION 2 or 3, chosen with -DFMI_VERSION). The functions of the
 * API a test FMU does not use are generated as stubs returning Error by tests/fmus/build.py.
 *
 * Variables: reals at value references 0..NR-1 (0 is time), integers at NR..NR+NI-1, Booleans at
 * NR+NI..NR+NI+NB-1. Continuous states are the reals X_VR[], their derivatives DX_VR[].
 * Co-Simulation: fixed internal RK4 steps of at most H_INT with event handling after each step.
 *
 * The model provides:
 *   model_start(M)  start values          model_calc(M)   derivatives and outputs from the rest
 *   model_z(M, z)   event indicators      model_event(M, &values_changed) -> 1 if another round
 *   model_dd(M, unknown, known) -> partial derivative (when HAS_DD)
 * and may set M->next_defined / M->next_event for time events.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#ifndef H_INT
#define H_INT 1e-4
#endif

typedef struct {
  double r[NR];
  int i[NI + 1];
  int b[NB + 1];
  int next_defined;
  double next_event;
  double pre_z[NZ + 1];
  int mode;   /* 0 instantiated, 1 initialization, 2 event, 3 continuous, 4 step */
  int cs;
} Model;

static void model_start(Model *m);
static void model_calc(Model *m);
static void model_z(Model *m, double *z);
static int model_event(Model *m, int *values_changed);
#if HAS_DD
static double model_dd(Model *m, unsigned unknown, unsigned known);
#endif

static Model *create(int cs) {
  Model *m = (Model *)calloc(1, sizeof(Model));
  if (!m) return NULL;
  m->cs = cs;
  model_start(m);
  model_calc(m);
  return m;
}

#ifndef MODEL_TERMINATE
#define MODEL_TERMINATE(m) 0   /* a model may ask the importer to end the simulation */
#endif
#ifndef MODEL_SET_INT_OK
#define MODEL_SET_INT_OK(m, vr) 1   /* a model may refuse an integer set in the wrong mode */
#endif

/* hooks of the hostile FMUs (hostile.c): code run on entry to instantiate, to the derivative call
   and to a Co-Simulation step */
#ifndef HOOK_INSTANTIATE
#define HOOK_INSTANTIATE() ((void)0)
#endif
#ifndef HOOK_DERIVATIVES
#define HOOK_DERIVATIVES() ((void)0)
#endif
#ifndef HOOK_DOSTEP
#define HOOK_DOSTEP() ((void)0)
#endif

#ifndef MODEL_FAILS
#define MODEL_FAILS(m) 0   /* a model may declare a condition under which its getters return Error */
#endif

static int get_reals(Model *m, const unsigned *vr, size_t n, double *v) {
  size_t k;
  model_calc(m);
  if (MODEL_FAILS(m)) return 3;
  for (k = 0; k < n; k++) {
    if (vr[k] >= NR) return 3;
    v[k] = m->r[vr[k]];
  }
  return 0;
}

static int set_reals(Model *m, const unsigned *vr, size_t n, const double *v) {
  size_t k;
  for (k = 0; k < n; k++) {
    if (vr[k] >= NR || vr[k] == 0) return 3;
    m->r[vr[k]] = v[k];
  }
  model_calc(m);
  return 0;
}


/* integers at NR..NR+NI-1 (both APIs' integer types are int) */
static int get_ints(Model *m, const unsigned *vr, size_t n, int *v) {
  size_t k;
  for (k = 0; k < n; k++) {
    if (vr[k] < NR || vr[k] >= NR + NI) return 3;
    v[k] = m->i[vr[k] - NR];
  }
  return 0;
}

static int set_ints(Model *m, const unsigned *vr, size_t n, const int *v) {
  size_t k;
  for (k = 0; k < n; k++) {
    if (vr[k] < NR || vr[k] >= NR + NI) return 3;
    if (!MODEL_SET_INT_OK(m, vr[k])) return 3;
    m->i[vr[k] - NR] = v[k];
  }
  model_calc(m);
  return 0;
}


static void store_z(Model *m) {
  double z[NZ + 1];
  int k;
  model_calc(m);
  model_z(m, z);
  for (k = 0; k < NZ; k++) m->pre_z[k] = z[k];
}

/* one round of the discrete update; 1 if the model wants another */
static int update(Model *m, int *values_changed) {
  int again = model_event(m, values_changed);
  model_calc(m);
  store_z(m);
  return again;
}

/* the Model Exchange accessors both APIs share */
static void set_states(Model *m, const double *x, size_t n) {
  size_t k;
  for (k = 0; k < n && k < NX; k++) m->r[X_VR[k]] = x[k];
}

static void get_states(Model *m, double *x, size_t n) {
  size_t k;
  for (k = 0; k < n && k < NX; k++) x[k] = m->r[X_VR[k]];
}

static void get_derivatives(Model *m, double *dx, size_t n) {
  size_t k;
  model_calc(m);
  for (k = 0; k < n && k < NX; k++) dx[k] = m->r[DX_VR[k]];
}

static void get_indicators(Model *m, double *z) {
  model_calc(m);
  model_z(m, z);
}

static void unit_nominals(double *x, size_t n) {
  size_t k;
  for (k = 0; k < n; k++) x[k] = 1.0;
}

static void reset(Model *m) {
  int cs = m->cs;
  memset(m, 0, sizeof(*m));
  m->cs = cs;
  model_start(m);
  model_calc(m);
}

static void exit_init(Model *m) {
  model_calc(m);
  store_z(m);
  m->mode = m->cs ? 4 : 2;
}

static int dd(Model *m, const unsigned *unk, size_t nu, const unsigned *kn, size_t nk, const double *seed,
              double *sens) {
#if HAS_DD
  size_t a, b;
  model_calc(m);
  for (a = 0; a < nu; a++) {
    sens[a] = 0.0;
    for (b = 0; b < nk; b++) sens[a] += model_dd(m, unk[a], kn[b]) * seed[b];
  }
  return 0;
#else
  (void)m; (void)unk; (void)nu; (void)kn; (void)nk; (void)seed; (void)sens;
  return 3;
#endif
}

static void derivs(Model *m, const double *x, double *dx) {
  int k;
  for (k = 0; k < NX; k++) m->r[X_VR[k]] = x[k];
  model_calc(m);
  for (k = 0; k < NX; k++) dx[k] = m->r[DX_VR[k]];
}

/* Co-Simulation step with fixed internal RK4 sub-steps and events after each */
static int do_step(Model *m, double t, double h) {
  double t_end = t + h;
  int n = (int)ceil(h / H_INT - 1e-9), s, k;
  if (n < 1) n = 1;
  for (s = 0; s < n; s++) {
    double dt = (t_end - m->r[0]) / (double)(n - s);
    double x[NX + 1], k1[NX + 1], k2[NX + 1], k3[NX + 1], k4[NX + 1], tmp[NX + 1], z[NZ + 1];
    double t0 = m->r[0];
    int event = 0, changed = 0;
    if (m->next_defined && t0 + dt > m->next_event) dt = m->next_event - t0;  /* stop at the time event */
    for (k = 0; k < NX; k++) x[k] = m->r[X_VR[k]];
#ifdef CS_EULER   /* one explicit Euler step per sub-step: a closed form for the CS tests */
    if (NX > 0) {
      derivs(m, x, k1);
      for (k = 0; k < NX; k++) m->r[X_VR[k]] = x[k] + dt * k1[k];
      (void)k2; (void)k3; (void)k4; (void)tmp;
    }
#else
    if (NX > 0) {
      derivs(m, x, k1);
      for (k = 0; k < NX; k++) tmp[k] = x[k] + 0.5 * dt * k1[k];
      m->r[0] = t0 + 0.5 * dt; derivs(m, tmp, k2);
      for (k = 0; k < NX; k++) tmp[k] = x[k] + 0.5 * dt * k2[k];
      derivs(m, tmp, k3);
      for (k = 0; k < NX; k++) tmp[k] = x[k] + dt * k3[k];
      m->r[0] = t0 + dt; derivs(m, tmp, k4);
      for (k = 0; k < NX; k++) m->r[X_VR[k]] = x[k] + dt / 6.0 * (k1[k] + 2 * k2[k] + 2 * k3[k] + k4[k]);
    }
#endif
    m->r[0] = t0 + dt;
    model_calc(m);
    model_z(m, z);
    for (k = 0; k < NZ; k++)
      if ((m->pre_z[k] > 0) != (z[k] > 0)) event = 1;
    if (m->next_defined && m->r[0] >= m->next_event) event = 1;
    if (event) {
      int round = 0;
      while (update(m, &changed) && round < 100) round++;
    } else {
      for (k = 0; k < NZ; k++) m->pre_z[k] = z[k];
    }
    if (m->r[0] < t_end - 1e-12 && s == n - 1) s--;   /* shortened by a time event: one more */
  }
  m->r[0] = t_end;
  model_calc(m);
  return 0;
}

#if FMI_VERSION == 3
#include "fmi3Functions.h"

const char *fmi3GetVersion(void) { return fmi3Version; }
fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean on, size_t n, const fmi3String cat[]) {
  (void)c; (void)on; (void)n; (void)cat; return fmi3OK;
}
fmi3Instance fmi3InstantiateModelExchange(fmi3String name, fmi3String token, fmi3String res, fmi3Boolean vis,
                                          fmi3Boolean log, fmi3InstanceEnvironment env, fmi3LogMessageCallback cb) {
  (void)name; (void)res; (void)vis; (void)log; (void)env; (void)cb;
  HOOK_INSTANTIATE();
  if (!token || strcmp(token, TOKEN) != 0) return NULL;
  return create(0);
}
fmi3Instance fmi3InstantiateCoSimulation(fmi3String name, fmi3String token, fmi3String res, fmi3Boolean vis,
                                         fmi3Boolean log, fmi3Boolean em, fmi3Boolean early,
                                         const fmi3ValueReference req[], size_t nreq, fmi3InstanceEnvironment env,
                                         fmi3LogMessageCallback cb, fmi3IntermediateUpdateCallback iu) {
  (void)name; (void)res; (void)vis; (void)log; (void)em; (void)early; (void)req; (void)nreq; (void)env;
  (void)cb; (void)iu;
  HOOK_INSTANTIATE();
  if (!token || strcmp(token, TOKEN) != 0) return NULL;
  return create(1);
}
void fmi3FreeInstance(fmi3Instance c) { free(c); }
fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean td, fmi3Float64 tol, fmi3Float64 t0,
                                       fmi3Boolean sd, fmi3Float64 stop) {
  Model *m = (Model *)c;
  (void)td; (void)tol; (void)sd; (void)stop;
  m->r[0] = t0;
  m->mode = 1;
  return fmi3OK;
}
fmi3Status fmi3ExitInitializationMode(fmi3Instance c) {
  exit_init((Model *)c);
  return fmi3OK;
}
fmi3Status fmi3EnterEventMode(fmi3Instance c) { ((Model *)c)->mode = 2; return fmi3OK; }
fmi3Status fmi3Terminate(fmi3Instance c) { (void)c; return fmi3OK; }
fmi3Status fmi3Reset(fmi3Instance c) {
  reset((Model *)c);
  return fmi3OK;
}
fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Float64 v[], size_t nv) {
  (void)nv; return get_reals((Model *)c, vr, n, v) ? fmi3Error : fmi3OK;
}
fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Float64 v[],
                          size_t nv) {
  (void)nv; return set_reals((Model *)c, vr, n, v) ? fmi3Error : fmi3OK;
}
fmi3Status fmi3GetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Int32 v[], size_t nv) {
  (void)nv; return get_ints((Model *)c, vr, n, v) ? fmi3Error : fmi3OK;
}
fmi3Status fmi3SetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Int32 v[], size_t nv) {
  (void)nv; return set_ints((Model *)c, vr, n, v) ? fmi3Error : fmi3OK;
}
fmi3Status fmi3GetBoolean(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Boolean v[], size_t nv) {
  Model *m = (Model *)c;
  size_t k;
  (void)nv;
  for (k = 0; k < n; k++) {
    if (vr[k] < NR + NI || vr[k] >= NR + NI + NB) return fmi3Error;
    v[k] = m->b[vr[k] - NR - NI] != 0;
  }
  return fmi3OK;
}
fmi3Status fmi3SetBoolean(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Boolean v[],
                          size_t nv) {
  Model *m = (Model *)c;
  size_t k;
  (void)nv;
  for (k = 0; k < n; k++) {
    if (vr[k] < NR + NI || vr[k] >= NR + NI + NB) return fmi3Error;
    m->b[vr[k] - NR - NI] = v[k] ? 1 : 0;
  }
  model_calc(m);
  return fmi3OK;
}
fmi3Status fmi3GetDirectionalDerivative(fmi3Instance c, const fmi3ValueReference unk[], size_t nu,
                                        const fmi3ValueReference kn[], size_t nk, const fmi3Float64 seed[],
                                        size_t ns, fmi3Float64 sens[], size_t nsens) {
  (void)ns; (void)nsens; return dd((Model *)c, unk, nu, kn, nk, seed, sens) ? fmi3Error : fmi3OK;
}
fmi3Status fmi3UpdateDiscreteStates(fmi3Instance c, fmi3Boolean *need, fmi3Boolean *term, fmi3Boolean *nc,
                                    fmi3Boolean *vc, fmi3Boolean *defined, fmi3Float64 *next) {
  Model *m = (Model *)c;
  int changed = 0;
  *need = update(m, &changed) != 0;
  *term = MODEL_TERMINATE(m) ? fmi3True : fmi3False;
  *nc = fmi3False;
  *vc = changed != 0;
  *defined = m->next_defined != 0;
  *next = m->next_event;
  return fmi3OK;
}
fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance c) { ((Model *)c)->mode = 3; return fmi3OK; }
fmi3Status fmi3CompletedIntegratorStep(fmi3Instance c, fmi3Boolean np, fmi3Boolean *enter, fmi3Boolean *term) {
  (void)c; (void)np; *enter = fmi3False; *term = fmi3False; return fmi3OK;
}
fmi3Status fmi3SetTime(fmi3Instance c, fmi3Float64 t) { ((Model *)c)->r[0] = t; return fmi3OK; }
fmi3Status fmi3SetContinuousStates(fmi3Instance c, const fmi3Float64 x[], size_t n) {
  set_states((Model *)c, x, n);
  return fmi3OK;
}
fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance c, fmi3Float64 dx[], size_t n) {
  HOOK_DERIVATIVES();
  get_derivatives((Model *)c, dx, n);
  return MODEL_FAILS((Model *)c) ? fmi3Error : fmi3OK;
}
fmi3Status fmi3GetEventIndicators(fmi3Instance c, fmi3Float64 z[], size_t n) {
  (void)n;
  get_indicators((Model *)c, z);
  return fmi3OK;
}
fmi3Status fmi3GetContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t n) {
  get_states((Model *)c, x, n);
  return fmi3OK;
}
fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t n) {
  (void)c;
  unit_nominals(x, n);
  return fmi3OK;
}
fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance c, size_t *n) { (void)c; *n = NZ; return fmi3OK; }
fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance c, size_t *n) { (void)c; *n = NX; return fmi3OK; }
fmi3Status fmi3EnterStepMode(fmi3Instance c) { ((Model *)c)->mode = 4; return fmi3OK; }
fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 t, fmi3Float64 h, fmi3Boolean np, fmi3Boolean *ev,
                      fmi3Boolean *term, fmi3Boolean *early, fmi3Float64 *last) {
  Model *m = (Model *)c;
  HOOK_DOSTEP();
  (void)np;
  if (fabs(t - m->r[0]) > 1e-9 * (1.0 + fabs(t))) return fmi3Error;
  do_step(m, t, h);
  *ev = fmi3False; *term = MODEL_TERMINATE(m) ? fmi3True : fmi3False; *early = fmi3False; *last = t + h;
  return fmi3OK;
}

#else /* FMI 2 */
#include "fmi2Functions.h"

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]) {
  (void)c; (void)on; (void)n; (void)cat; return fmi2OK;
}
fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String res,
                              const fmi2CallbackFunctions *f, fmi2Boolean vis, fmi2Boolean log) {
  (void)name; (void)res; (void)f; (void)vis; (void)log;
  HOOK_INSTANTIATE();
  if (!guid || strcmp(guid, TOKEN) != 0) return NULL;
  return create(type == fmi2CoSimulation);
}
void fmi2FreeInstance(fmi2Component c) { free(c); }
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean td, fmi2Real tol, fmi2Real t0, fmi2Boolean sd,
                               fmi2Real stop) {
  (void)td; (void)tol; (void)sd; (void)stop;
  ((Model *)c)->r[0] = t0;
  return fmi2OK;
}
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { ((Model *)c)->mode = 1; return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
  exit_init((Model *)c);
  return fmi2OK;
}
fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) {
  reset((Model *)c);
  return fmi2OK;
}
fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
  return get_reals((Model *)c, vr, n, v) ? fmi2Error : fmi2OK;
}
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
  return set_reals((Model *)c, vr, n, v) ? fmi2Error : fmi2OK;
}
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) {
  return get_ints((Model *)c, vr, n, v) ? fmi2Error : fmi2OK;
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) {
  return set_ints((Model *)c, vr, n, v) ? fmi2Error : fmi2OK;
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) {
  Model *m = (Model *)c;
  size_t k;
  for (k = 0; k < n; k++) {
    if (vr[k] < NR + NI || vr[k] >= NR + NI + NB) return fmi2Error;
    v[k] = m->b[vr[k] - NR - NI];
  }
  return fmi2OK;
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) {
  Model *m = (Model *)c;
  size_t k;
  for (k = 0; k < n; k++) {
    if (vr[k] < NR + NI || vr[k] >= NR + NI + NB) return fmi2Error;
    m->b[vr[k] - NR - NI] = v[k] != 0;
  }
  model_calc(m);
  return fmi2OK;
}
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference unk[], size_t nu,
                                        const fmi2ValueReference kn[], size_t nk, const fmi2Real seed[],
                                        fmi2Real sens[]) {
  return dd((Model *)c, unk, nu, kn, nk, seed, sens) ? fmi2Error : fmi2OK;
}
fmi2Status fmi2EnterEventMode(fmi2Component c) { ((Model *)c)->mode = 2; return fmi2OK; }
fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info) {
  Model *m = (Model *)c;
  int changed = 0;
  info->newDiscreteStatesNeeded = update(m, &changed) != 0;
  info->terminateSimulation = MODEL_TERMINATE(m) ? fmi2True : fmi2False;
  info->nominalsOfContinuousStatesChanged = fmi2False;
  info->valuesOfContinuousStatesChanged = changed != 0;
  info->nextEventTimeDefined = m->next_defined != 0;
  info->nextEventTime = m->next_event;
  return fmi2OK;
}
fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) { ((Model *)c)->mode = 3; return fmi2OK; }
fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean np, fmi2Boolean *enter, fmi2Boolean *term) {
  (void)c; (void)np; *enter = fmi2False; *term = fmi2False; return fmi2OK;
}
fmi2Status fmi2SetTime(fmi2Component c, fmi2Real t) { ((Model *)c)->r[0] = t; return fmi2OK; }
fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t n) {
  set_states((Model *)c, x, n);
  return fmi2OK;
}
fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t n) {
  HOOK_DERIVATIVES();
  get_derivatives((Model *)c, dx, n);
  return MODEL_FAILS((Model *)c) ? fmi2Error : fmi2OK;
}
fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t n) {
  (void)n;
  get_indicators((Model *)c, z);
  return fmi2OK;
}
fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t n) {
  get_states((Model *)c, x, n);
  return fmi2OK;
}
fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x[], size_t n) {
  (void)c;
  unit_nominals(x, n);
  return fmi2OK;
}
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean np) {
  HOOK_DOSTEP();
  Model *m = (Model *)c;
  (void)np;
  if (fabs(t - m->r[0]) > 1e-9 * (1.0 + fabs(t))) return fmi2Error;
  do_step(m, t, h);
  return MODEL_TERMINATE(m) ? fmi2Discard : fmi2OK;   /* FMI 2: Discard, then fmi2Terminated says why */
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
  if (s != fmi2Terminated) return fmi2Discard;
  *value = MODEL_TERMINATE((Model *)c) ? fmi2True : fmi2False;
  return fmi2OK;
}
#endif
