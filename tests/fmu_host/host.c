/*
 * host.c -- a small FMI 2.0 / 3.0 importer with no Python, for the FMU export tests.
 *
 *   host BINARY.so TOKEN 2|3 cs|me STOP STEP RTOL NX NZ VR... [--input VR T0 V0 T1 V1 ...]
 *
 * dlopens the FMU's binary (FMI version 2 or 3), instantiates it, initialises it, then either steps
 * it (Co-Simulation: doStep every STEP) or integrates it (Model Exchange: SUNDIALS CVode, BDF with the
 * dense direct solver and its difference-quotient Jacobian, as FMPy's CVode integrator; relative
 * tolerance RTOL, absolute RTOL x each state's nominal; root finding on the NZ event indicators, the
 * FMU's next event time as a stop time, the FMI event iteration and CVodeReInit after every event),
 * and prints "t,v1,v2,..." for the Float64 / Real value references VR at every multiple of STEP, and
 * before and after every event. NX, NZ: the numbers of continuous states and event indicators (from
 * modelDescription.xml). An optional input is a piecewise-linear table applied before each
 * evaluation. Exit status 0 on success, 1 on any FMI or CVode error (reported on stderr).
 *
 * CVode's library is the scikit-sundae wheel's (no headers: the few SUNDIALS 7 declarations needed
 * are written below, double precision, 32-bit indices, no MPI).
 */
#include <dlfcn.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2FunctionTypes.h"
#include "fmi3FunctionTypes.h"

/* ---- SUNDIALS 7 (CVode) ---- */
typedef struct _SUNContext *SUNContext;
typedef struct _generic_N_Vector *N_Vector;
typedef struct _generic_SUNMatrix *SUNMatrix;
typedef struct _generic_SUNLinearSolver *SUNLinearSolver;
typedef int (*CVRhsFn)(double t, N_Vector y, N_Vector ydot, void *user_data);
typedef int (*CVRootFn)(double t, N_Vector y, double *gout, void *user_data);
int SUNContext_Create(int comm, SUNContext *ctx);
int SUNContext_Free(SUNContext *ctx);
N_Vector N_VNew_Serial(int n, SUNContext ctx);
double *N_VGetArrayPointer(N_Vector v);
void N_VDestroy(N_Vector v);
SUNMatrix SUNDenseMatrix(int m, int n, SUNContext ctx);
void SUNMatDestroy(SUNMatrix a);
SUNLinearSolver SUNLinSol_Dense(N_Vector y, SUNMatrix a, SUNContext ctx);
int SUNLinSolFree(SUNLinearSolver s);
void *CVodeCreate(int lmm, SUNContext ctx);
int CVodeInit(void *mem, CVRhsFn f, double t0, N_Vector y0);
int CVodeReInit(void *mem, double t0, N_Vector y0);
int CVodeSVtolerances(void *mem, double rtol, N_Vector atol);
int CVodeSetUserData(void *mem, void *data);
int CVodeSetLinearSolver(void *mem, SUNLinearSolver ls, SUNMatrix a);
int CVodeRootInit(void *mem, int nrtfn, CVRootFn g);
int CVodeSetStopTime(void *mem, double tstop);
int CVodeSetMaxNumSteps(void *mem, long mxsteps);
int CVode(void *mem, double tout, N_Vector yout, double *tret, int itask);
void CVodeFree(void **mem);
#define CV_BDF 2
#define CV_NORMAL 1
#define CV_ROOT_RETURN 2

/* ---- the FMU, behind one set of operations for both versions ---- */
typedef struct {
  int version, me, nx, nz, in_vr;
  void *lib, *inst;
  double t;
} host;

static int n_in = 0;
static double in_t[4096], in_v[4096];

static double input_at(double t) {
  int k;
  if (t <= in_t[0]) return in_v[0];
  for (k = 1; k < n_in; k++)
    if (t <= in_t[k]) return in_v[k - 1] + (in_v[k] - in_v[k - 1]) * (t - in_t[k - 1]) / (in_t[k] - in_t[k - 1]);
  return in_v[n_in - 1];
}

static void *sym(host *H, const char *name) {
  void *f = dlsym(H->lib, name);
  if (!f) fprintf(stderr, "missing %s\n", name);
  return f;
}

#define CALL3(name, ...) (((name##TYPE *)sym(H, #name)) ? ((name##TYPE *)sym(H, #name))(__VA_ARGS__) : fmi3Fatal)
#define CALL2(name, ...) (((name##TYPE *)sym(H, #name)) ? ((name##TYPE *)sym(H, #name))(__VA_ARGS__) : fmi2Fatal)
#define OK(call) do { if ((call) != 0) { fprintf(stderr, "failed: %s (line %d)\n", #call, __LINE__); return 1; } } while (0)

static int status(int s, const char *what) {
  if (s <= 1) return 0;   /* OK, Warning (both versions) */
  fprintf(stderr, "FMI error %d in %s\n", s, what);
  return 1;
}

static void logger3(fmi3InstanceEnvironment env, fmi3Status st, fmi3String category, fmi3String message) {
  (void)env;
  if (st > fmi3OK) fprintf(stderr, "[%d] %s: %s\n", (int)st, category, message);
}

static void logger2(fmi2ComponentEnvironment env, fmi2String name, fmi2Status st, fmi2String category,
                    fmi2String message, ...) {
  va_list ap;
  (void)env; (void)name;
  if (st <= fmi2OK) return;
  fprintf(stderr, "[%d] %s: ", (int)st, category);
  va_start(ap, message);
  vfprintf(stderr, message, ap);
  va_end(ap);
  fprintf(stderr, "\n");
}

static fmi2CallbackFunctions callbacks2 = {logger2, calloc, free, NULL, NULL};

static int instantiate(host *H, const char *token, double stop) {
  if (H->version == 3) {
    fmi3InstantiateModelExchangeTYPE *me = (fmi3InstantiateModelExchangeTYPE *)sym(H, "fmi3InstantiateModelExchange");
    fmi3InstantiateCoSimulationTYPE *cs = (fmi3InstantiateCoSimulationTYPE *)sym(H, "fmi3InstantiateCoSimulation");
    if (!me || !cs) return 1;
    H->inst = H->me ? me("host", token, NULL, fmi3False, fmi3False, NULL, logger3)
                    : cs("host", token, NULL, fmi3False, fmi3False, fmi3False, fmi3False, NULL, 0, NULL, logger3, NULL);
    if (!H->inst) return 1;
    return status(CALL3(fmi3EnterInitializationMode, H->inst, fmi3False, 0.0, 0.0, fmi3True, stop), "enter init");
  } else {
    fmi2InstantiateTYPE *inst2 = (fmi2InstantiateTYPE *)sym(H, "fmi2Instantiate");
    if (!inst2) return 1;
    H->inst = inst2("host", H->me ? fmi2ModelExchange : fmi2CoSimulation, token, NULL, &callbacks2, fmi2False,
                    fmi2False);
    if (!H->inst) return 1;
    if (status(CALL2(fmi2SetupExperiment, H->inst, fmi2False, 0.0, 0.0, fmi2True, stop), "setup")) return 1;
    return status(CALL2(fmi2EnterInitializationMode, H->inst), "enter init");
  }
}

static int get_real(host *H, const unsigned *vr, int n, double *v) {
  if (H->version == 3) return status(CALL3(fmi3GetFloat64, H->inst, vr, (size_t)n, v, (size_t)n), "get");
  return status(CALL2(fmi2GetReal, H->inst, vr, (size_t)n, v), "get");
}

static int set_input(host *H, double t) {
  unsigned vr = (unsigned)H->in_vr;
  double u;
  if (H->in_vr < 0) return 0;
  u = input_at(t);
  if (H->version == 3) return status(CALL3(fmi3SetFloat64, H->inst, &vr, 1, &u, 1), "set input");
  return status(CALL2(fmi2SetReal, H->inst, &vr, 1, &u), "set input");
}

static int exit_init(host *H) {
  if (H->version == 3) return status(CALL3(fmi3ExitInitializationMode, H->inst), "exit init");
  return status(CALL2(fmi2ExitInitializationMode, H->inst), "exit init");
}

/* the event iteration (the FMU is in event mode), then continuous-time mode */
static int event_iteration(host *H, int *values_changed, int *next_defined, double *next_time) {
  *values_changed = 0;
  if (H->version == 3) {
    fmi3Boolean need = fmi3True, term, nom, changed, def;
    while (need) {
      if (status(CALL3(fmi3UpdateDiscreteStates, H->inst, &need, &term, &nom, &changed, &def, next_time), "update"))
        return 1;
      *values_changed |= changed;
      *next_defined = def;
    }
    return status(CALL3(fmi3EnterContinuousTimeMode, H->inst), "enter continuous-time mode");
  } else {
    fmi2EventInfo ei;
    ei.newDiscreteStatesNeeded = fmi2True;
    while (ei.newDiscreteStatesNeeded) {
      if (status(CALL2(fmi2NewDiscreteStates, H->inst, &ei), "new discrete states")) return 1;
      *values_changed |= ei.valuesOfContinuousStatesChanged;
      *next_defined = ei.nextEventTimeDefined;
      *next_time = ei.nextEventTime;
    }
    return status(CALL2(fmi2EnterContinuousTimeMode, H->inst), "enter continuous-time mode");
  }
}

static int enter_event_mode(host *H) {
  if (H->version == 3) return status(CALL3(fmi3EnterEventMode, H->inst), "enter event mode");
  return status(CALL2(fmi2EnterEventMode, H->inst), "enter event mode");
}

/* time, input and states into the FMU */
static int set_point(host *H, double t, const double *x) {
  if (H->version == 3) {
    if (status(CALL3(fmi3SetTime, H->inst, t), "set time") || set_input(H, t)) return 1;
    return H->nx ? status(CALL3(fmi3SetContinuousStates, H->inst, x, (size_t)H->nx), "set states") : 0;
  }
  if (status(CALL2(fmi2SetTime, H->inst, t), "set time") || set_input(H, t)) return 1;
  return H->nx ? status(CALL2(fmi2SetContinuousStates, H->inst, x, (size_t)H->nx), "set states") : 0;
}

static int get_states(host *H, double *x) {
  if (!H->nx) return 0;
  if (H->version == 3) return status(CALL3(fmi3GetContinuousStates, H->inst, x, (size_t)H->nx), "get states");
  return status(CALL2(fmi2GetContinuousStates, H->inst, x, (size_t)H->nx), "get states");
}

static int get_nominals(host *H, double *x) {
  if (!H->nx) return 0;
  if (H->version == 3)
    return status(CALL3(fmi3GetNominalsOfContinuousStates, H->inst, x, (size_t)H->nx), "get nominals");
  return status(CALL2(fmi2GetNominalsOfContinuousStates, H->inst, x, (size_t)H->nx), "get nominals");
}

static int completed_step(host *H) {
  if (H->version == 3) {
    fmi3Boolean enter, term;
    return status(CALL3(fmi3CompletedIntegratorStep, H->inst, fmi3True, &enter, &term), "completed step");
  } else {
    fmi2Boolean enter, term;
    return status(CALL2(fmi2CompletedIntegratorStep, H->inst, fmi2True, &enter, &term), "completed step");
  }
}

/* CVode's callbacks: a recoverable failure (1) lets CVode retry with a smaller step */
static int rhs(double t, N_Vector y, N_Vector ydot, void *data) {
  host *H = (host *)data;
  double *dx = N_VGetArrayPointer(ydot);
  if (!H->nx) { dx[0] = 0.0; return 0; }
  if (set_point(H, t, N_VGetArrayPointer(y))) return 1;
  if (H->version == 3) return status(CALL3(fmi3GetContinuousStateDerivatives, H->inst, dx, (size_t)H->nx), "der");
  return status(CALL2(fmi2GetDerivatives, H->inst, dx, (size_t)H->nx), "der");
}

static int roots(double t, N_Vector y, double *g, void *data) {
  host *H = (host *)data;
  if (set_point(H, t, N_VGetArrayPointer(y))) return 1;
  if (H->version == 3) return status(CALL3(fmi3GetEventIndicators, H->inst, g, (size_t)H->nz), "indicators");
  return status(CALL2(fmi2GetEventIndicators, H->inst, g, (size_t)H->nz), "indicators");
}

static const unsigned *print_vr;
static int print_n;

static int print_row(host *H, double t) {
  double vals[64];
  int k;
  if (get_real(H, print_vr, print_n, vals)) return 1;
  printf("%.17g", t);
  for (k = 0; k < print_n; k++) printf(",%.17g", vals[k]);
  printf("\n");
  return 0;
}

static int run_cs(host *H, double stop, double step) {
  long i, n = (long)floor(stop / step + 0.5);
  double t = 0.0;
  OK(print_row(H, 0.0));
  for (i = 0; i < n; i++) {
    double next = (double)(i + 1) * step;   /* communication points k * step, as fmpy's */
    OK(set_input(H, t));
    if (H->version == 3) {
      fmi3Boolean ev, term, early;
      double last;
      OK(status(CALL3(fmi3DoStep, H->inst, t, next - t, fmi3True, &ev, &term, &early, &last), "doStep"));
    } else {
      OK(status(CALL2(fmi2DoStep, H->inst, t, next - t, fmi2True), "doStep"));
    }
    t = next;
    OK(print_row(H, t));
  }
  return 0;
}

typedef struct {
  SUNContext ctx;
  N_Vector y, atol;
  SUNMatrix A;
  SUNLinearSolver LS;
  void *mem;
} cvode;

static int cvode_new(host *H, cvode *C, double rtol) {
  int n = H->nx > 0 ? H->nx : 1, k;
  double *a;
  memset(C, 0, sizeof(*C));
  if (SUNContext_Create(0, &C->ctx) != 0) return 1;
  C->y = N_VNew_Serial(n, C->ctx);
  C->atol = N_VNew_Serial(n, C->ctx);
  C->A = SUNDenseMatrix(n, n, C->ctx);
  C->LS = SUNLinSol_Dense(C->y, C->A, C->ctx);
  C->mem = CVodeCreate(CV_BDF, C->ctx);
  if (!C->y || !C->atol || !C->A || !C->LS || !C->mem) return 1;
  a = N_VGetArrayPointer(C->atol);
  N_VGetArrayPointer(C->y)[0] = 0.0;
  a[0] = 1.0;
  if (get_states(H, N_VGetArrayPointer(C->y)) || get_nominals(H, a)) return 1;
  for (k = 0; k < n; k++) a[k] *= rtol;
  OK(CVodeInit(C->mem, rhs, H->t, C->y));
  OK(CVodeSVtolerances(C->mem, rtol, C->atol));
  OK(CVodeSetUserData(C->mem, H));
  OK(CVodeSetLinearSolver(C->mem, C->LS, C->A));
  OK(CVodeSetMaxNumSteps(C->mem, 1000000));
  if (H->nz > 0) OK(CVodeRootInit(C->mem, H->nz, roots));
  return 0;
}

static void cvode_free(cvode *C) {
  if (C->mem) CVodeFree(&C->mem);
  if (C->LS) SUNLinSolFree(C->LS);
  if (C->A) SUNMatDestroy(C->A);
  if (C->y) N_VDestroy(C->y);
  if (C->atol) N_VDestroy(C->atol);
  if (C->ctx) SUNContext_Free(&C->ctx);
}

/* one event at H->t: rows before and after, the event iteration, a restart of CVode */
static int handle_event(host *H, cvode *C, int *next_defined, double *next_time) {
  int changed;
  OK(print_row(H, H->t));
  OK(enter_event_mode(H));
  OK(event_iteration(H, &changed, next_defined, next_time));
  OK(get_states(H, N_VGetArrayPointer(C->y)));
  OK(CVodeReInit(C->mem, H->t, C->y));
  OK(print_row(H, H->t));
  return 0;
}

/* integrate to tout: CVode up to the next output or time event, events handled on the way */
static int advance(host *H, cvode *C, double tout, int *next_defined, double *next_time) {
  while (H->t < tout) {
    double tstop = *next_defined && *next_time < tout ? *next_time : tout, tret;
    int flag, time_event;
    OK(CVodeSetStopTime(C->mem, tstop));
    flag = CVode(C->mem, tstop, C->y, &tret, CV_NORMAL);
    if (flag < 0) {
      fprintf(stderr, "CVode failed (flag %d) at t=%.17g\n", flag, tret);
      return 1;
    }
    H->t = tret;
    OK(set_point(H, H->t, N_VGetArrayPointer(C->y)));
    OK(completed_step(H));
    time_event = *next_defined && H->t >= *next_time;
    if (flag == CV_ROOT_RETURN || time_event) OK(handle_event(H, C, next_defined, next_time));
  }
  return 0;
}

static int run_me(host *H, double stop, double step, double rtol) {
  long i, n = (long)floor(stop / step + 0.5);
  int changed, next_defined = 0, rc = 0;
  double next_time = 0.0;
  cvode C;
  OK(event_iteration(H, &changed, &next_defined, &next_time));
  if (cvode_new(H, &C, rtol)) {
    fprintf(stderr, "cannot set CVode up\n");
    cvode_free(&C);
    return 1;
  }
  rc = print_row(H, 0.0);
  for (i = 0; i < n && rc == 0; i++) {
    double tout = (double)(i + 1) * step;
    rc = advance(H, &C, tout, &next_defined, &next_time);
    if (rc == 0) rc = print_row(H, tout);
  }
  cvode_free(&C);
  return rc;
}

static int terminate(host *H) {
  if (H->version == 3) {
    if (status(CALL3(fmi3Terminate, H->inst), "terminate")) return 1;
    CALL3(fmi3FreeInstance, H->inst);
  } else {
    if (status(CALL2(fmi2Terminate, H->inst), "terminate")) return 1;
    CALL2(fmi2FreeInstance, H->inst);
  }
  return 0;
}

int main(int argc, char **argv) {
  static unsigned vrs[64];
  host H;
  int k, nvr = 0;
  double stop, step, rtol;
  if (argc < 10) {
    fprintf(stderr, "usage: host BINARY TOKEN 2|3 cs|me STOP STEP RTOL NX NZ VR... [--input VR T0 V0 ...]\n");
    return 2;
  }
  memset(&H, 0, sizeof(H));
  H.version = atoi(argv[3]);
  H.me = strcmp(argv[4], "me") == 0;
  stop = atof(argv[5]);
  step = atof(argv[6]);
  rtol = atof(argv[7]);
  H.nx = atoi(argv[8]);
  H.nz = atoi(argv[9]);
  H.in_vr = -1;
  for (k = 10; k < argc; k++) {
    if (strcmp(argv[k], "--input") == 0 && k + 1 < argc) {
      H.in_vr = atoi(argv[++k]);
      for (k++; k + 1 < argc && n_in < 4096; k += 2) { in_t[n_in] = atof(argv[k]); in_v[n_in++] = atof(argv[k + 1]); }
      break;
    }
    if (nvr < 64) vrs[nvr++] = (unsigned)atoi(argv[k]);
  }
  print_vr = vrs;
  print_n = nvr;
  if ((H.version != 2 && H.version != 3) || !(step > 0.0) || !(stop >= 0.0) || !(rtol > 0.0)) {
    fprintf(stderr, "bad arguments\n");
    return 2;
  }
  H.lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
  if (!H.lib) { fprintf(stderr, "dlopen: %s\n", dlerror()); return 1; }
  OK(instantiate(&H, argv[2], stop));
  OK(set_input(&H, 0.0));
  OK(exit_init(&H));
  OK(H.me ? run_me(&H, stop, step, rtol) : run_cs(&H, stop, step));
  OK(terminate(&H));
  return 0;
}
