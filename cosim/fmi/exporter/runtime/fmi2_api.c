/*
 * fmi2_api.c -- the FMI 2.0 layer of an exported cosim FMU (Model Exchange and Co-Simulation),
 * strict like fmi3_api.c: calls are checked against the FMI 2.0 state machine and their arguments.
 */
#include <limits.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fmu_model.h"

typedef struct {
  fmi2CallbackFunctions cb;
  double t_start, t_stop;
  int stop_defined;
} api2;

static void logger2(void *inst, int status, const char *category, const char *message) {
  fmu_inst *m = (fmu_inst *)inst;
  api2 *a = (api2 *)m->api;
  char buf[2048];
  size_t i, j = 0;
  if (!a || !a->cb.logger) return;
  /* the FMI 2 logger takes a printf format: escape '%' */
  for (i = 0; message[i] && j + 2 < sizeof(buf); i++) {
    if (message[i] == '%') buf[j++] = '%';
    buf[j++] = message[i];
  }
  buf[j] = 0;
  a->cb.logger(a->cb.componentEnvironment, m->name, (fmi2Status)status, category, buf);
}

#define B(ph) FMU_PHASE_BIT(ph)
#define ANY_BUT_ERROR FMU_ANY_BUT_ERROR
#define CHECK(f, mask) \
  fmu_inst *m = (fmu_inst *)c; \
  if (!fmu_allowed(m, f, mask)) return fmi2Error;
#define ONLY(kind_, f) \
  if (!fmu_kind_is(m, (kind_), f)) return fmi2Error;

static fmi2Status st(int s) { return (fmi2Status)s; }

static fmi2Status unsupported(fmi2Component c, const char *what) {
  fmu_inst *m = (fmu_inst *)c;
  if (m) fmu_logf(m, FMU_ERROR, "logStatusError", "%s is not supported by this FMU", what);
  return fmi2Error;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
  CHECK("fmi2SetDebugLogging", ANY_BUT_ERROR | B(PH_ERROR));
  (void)nCategories; (void)categories;
  m->logging = loggingOn ? 1 : 0;
  return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
  fmu_inst *m;
  api2 *a;
  (void)fmuResourceLocation; (void)visible;
  if (!functions || !fmuGUID || strcmp(fmuGUID, fmu_token) != 0 ||
      (fmuType != fmi2ModelExchange && fmuType != fmi2CoSimulation)) {
    if (functions && functions->logger)
      functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                        "GUID or FMU type does not match this FMU");
    return NULL;
  }
  m = fmu_new(fmuType == fmi2ModelExchange ? FMU_ME : FMU_CS, instanceName);
  a = (api2 *)calloc(1, sizeof(api2));
  if (!m || !a) {
    fmu_free(m);
    free(a);
    return NULL;
  }
  a->cb = *functions;
  m->api = a;
  m->log = logger2;
  m->logging = loggingOn ? 1 : 0;
  return m;
}

void fmi2FreeInstance(fmi2Component c) {
  fmu_inst *m = (fmu_inst *)c;
  if (!m) return;
  free(m->api);
  m->api = NULL;
  fmu_free(m);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
  api2 *a;
  CHECK("fmi2SetupExperiment", B(PH_INSTANTIATED));
  (void)toleranceDefined; (void)tolerance;
  a = (api2 *)m->api;
  a->t_start = startTime;
  a->stop_defined = stopTimeDefined ? 1 : 0;
  a->t_stop = stopTime;
  return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
  api2 *a;
  CHECK("fmi2EnterInitializationMode", B(PH_INSTANTIATED));
  a = (api2 *)m->api;
  return st(fmu_enter_init(m, a->t_start, a->stop_defined, a->t_stop));
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
  CHECK("fmi2ExitInitializationMode", B(PH_INIT));
  return st(fmu_exit_init(m));
}

fmi2Status fmi2Terminate(fmi2Component c) {
  CHECK("fmi2Terminate", B(PH_EVENT) | B(PH_CONT) | B(PH_STEP) | B(PH_INIT));
  m->phase = PH_TERMINATED;
  return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
  api2 *a;
  CHECK("fmi2Reset", ANY_BUT_ERROR | B(PH_ERROR));
  fmu_reset(m);
  a = (api2 *)m->api;
  a->t_start = 0.0;
  a->stop_defined = 0;
  return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
  CHECK("fmi2GetReal", ANY_BUT_ERROR | B(PH_ERROR));
  if (nvr > 0 && (!vr || !value)) return fmi2Error;
  return st(fmu_get_real(m, vr, nvr, value));
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
  CHECK("fmi2SetReal", B(PH_INSTANTIATED) | B(PH_INIT) | B(PH_EVENT) | B(PH_CONT) | B(PH_STEP));
  if (nvr > 0 && (!vr || !value)) return fmi2Error;
  return st(fmu_set_real(m, vr, nvr, value));
}

/* the discrete outputs: modes as Boolean, counters as Integer (saturated to its 32 bits) */
static fmi2Status get_discrete(fmi2Component c, int type, const char *f, const fmi2ValueReference vr[], size_t nvr,
                               fmi2Integer *ints, fmi2Boolean *bools) {
  long long buf[64];
  size_t k0, k;
  CHECK(f, ANY_BUT_ERROR | B(PH_ERROR));
  if (nvr > 0 && (!vr || (!ints && !bools))) return fmi2Error;
  for (k0 = 0; k0 < nvr; k0 += 64) {
    size_t n = nvr - k0 < 64 ? nvr - k0 : 64;
    fmi2Status s = st(fmu_get_discrete(m, type, f, vr + k0, n, buf));
    if (s != fmi2OK) return s;
    for (k = 0; k < n; k++) {
      long long x = buf[k] > INT_MAX ? INT_MAX : buf[k] < INT_MIN ? INT_MIN : buf[k];
      if (ints) ints[k0 + k] = (fmi2Integer)x;
      else bools[k0 + k] = x != 0 ? fmi2True : fmi2False;
    }
  }
  return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
  return get_discrete(c, VT_INTEGER, "fmi2GetInteger", vr, nvr, value, NULL);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
  return get_discrete(c, VT_BOOLEAN, "fmi2GetBoolean", vr, nvr, NULL, value);
}

/* none of the other types, and nothing but Real can be set */
#define NO_VARIABLES(name, ctype, qual)                                                                  \
  fmi2Status name(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, qual ctype value[]) {       \
    CHECK(#name, ANY_BUT_ERROR | B(PH_ERROR));                                                           \
    (void)value;                                                                                         \
    if (nvr == 0) return fmi2OK;                                                                         \
    fmu_logf(m, FMU_ERROR, "logStatusError", "%s: no variable of this FMU is accessed with this function (vr %u)", #name, \
             vr ? vr[0] : 0u);                                                                           \
    return fmi2Error;                                                                                    \
  }
NO_VARIABLES(fmi2GetString, fmi2String, )
NO_VARIABLES(fmi2SetInteger, fmi2Integer, const)
NO_VARIABLES(fmi2SetBoolean, fmi2Boolean, const)
NO_VARIABLES(fmi2SetString, fmi2String, const)

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
  fmu_state *s;
  CHECK("fmi2GetFMUstate", ANY_BUT_ERROR | B(PH_ERROR));
  if (!FMUstate) return fmi2Error;
  s = fmu_state_get(m, (fmu_state *)*FMUstate);
  if (!s) return fmi2Error;
  *FMUstate = s;
  return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
  CHECK("fmi2SetFMUstate", ANY_BUT_ERROR | B(PH_ERROR));
  if (!FMUstate) return fmi2Error;
  return st(fmu_state_set(m, (const fmu_state *)FMUstate));
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
  if (!c) return fmi2Error;
  if (FMUstate) {
    fmu_state_free((fmu_state *)*FMUstate);
    *FMUstate = NULL;
  }
  return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
  CHECK("fmi2SerializedFMUstateSize", ANY_BUT_ERROR | B(PH_ERROR));
  (void)FMUstate;
  if (!size) return fmi2Error;
  *size = fmu_state_size();
  return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
  CHECK("fmi2SerializeFMUstate", ANY_BUT_ERROR | B(PH_ERROR));
  if (!FMUstate || !serializedState || fmu_state_serialize((const fmu_state *)FMUstate, serializedState, size) != 0) {
    fmu_logf(m, FMU_ERROR, "logStatusError", "fmi2SerializeFMUstate: buffer of %zu bytes, need %zu", size,
             fmu_state_size());
    return fmi2Error;
  }
  return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
  fmu_state *s;
  CHECK("fmi2DeSerializeFMUstate", ANY_BUT_ERROR | B(PH_ERROR));
  if (!serializedState || !FMUstate) return fmi2Error;
  s = fmu_state_deserialize(m, serializedState, size);
  if (!s) return fmi2Error;
  if (*FMUstate) fmu_state_free((fmu_state *)*FMUstate);
  *FMUstate = s;
  return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
  CHECK("fmi2GetDirectionalDerivative", B(PH_INIT) | B(PH_EVENT) | B(PH_CONT) | B(PH_STEP) | B(PH_TERMINATED));
  return st(fmu_directional(m, vUnknown_ref, nUnknown, vKnown_ref, nKnown, dvKnown, dvUnknown));
}

/* ---- Model Exchange ---- */
fmi2Status fmi2EnterEventMode(fmi2Component c) {
  CHECK("fmi2EnterEventMode", B(PH_CONT) | B(PH_EVENT));
  ONLY(FMU_ME, "fmi2EnterEventMode");
  m->phase = PH_EVENT;
  return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info) {
  int changed = 0, rc, next_defined = 0;
  double next_time = 0.0;
  CHECK("fmi2NewDiscreteStates", B(PH_EVENT));
  ONLY(FMU_ME, "fmi2NewDiscreteStates");
  if (!info) return fmi2Error;
  rc = fmu_update_discrete(m, &changed, &next_defined, &next_time);
  info->newDiscreteStatesNeeded = fmi2False;
  info->terminateSimulation = fmi2False;
  info->nominalsOfContinuousStatesChanged = fmi2False;
  info->valuesOfContinuousStatesChanged = changed ? fmi2True : fmi2False;
  info->nextEventTimeDefined = next_defined ? fmi2True : fmi2False;
  info->nextEventTime = next_time;
  return st(rc);
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
  CHECK("fmi2EnterContinuousTimeMode", B(PH_EVENT));
  ONLY(FMU_ME, "fmi2EnterContinuousTimeMode");
  m->phase = PH_CONT;
  return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation) {
  CHECK("fmi2CompletedIntegratorStep", B(PH_CONT));
  (void)noSetFMUStatePriorToCurrentPoint;
  if (enterEventMode) *enterEventMode = fmi2False;
  if (terminateSimulation) *terminateSimulation = fmi2False;
  return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
  CHECK("fmi2SetTime", B(PH_EVENT) | B(PH_CONT));
  ONLY(FMU_ME, "fmi2SetTime");
  return st(fmu_set_time(m, time));
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
  CHECK("fmi2SetContinuousStates", B(PH_EVENT) | B(PH_CONT));
  ONLY(FMU_ME, "fmi2SetContinuousStates");
  return st(fmu_set_states(m, x, nx));
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
  CHECK("fmi2GetDerivatives", B(PH_INIT) | B(PH_EVENT) | B(PH_CONT) | B(PH_TERMINATED));
  ONLY(FMU_ME, "fmi2GetDerivatives");
  return st(fmu_get_derivatives(m, derivatives, nx));
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni) {
  CHECK("fmi2GetEventIndicators", B(PH_INIT) | B(PH_EVENT) | B(PH_CONT) | B(PH_TERMINATED));
  ONLY(FMU_ME, "fmi2GetEventIndicators");
  return st(fmu_get_indicators(m, eventIndicators, ni));
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
  CHECK("fmi2GetContinuousStates", B(PH_INIT) | B(PH_EVENT) | B(PH_CONT) | B(PH_TERMINATED));
  ONLY(FMU_ME, "fmi2GetContinuousStates");
  return st(fmu_get_states(m, x, nx));
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
  CHECK("fmi2GetNominalsOfContinuousStates", ANY_BUT_ERROR);
  ONLY(FMU_ME, "fmi2GetNominalsOfContinuousStates");
  return st(fmu_get_nominals(m, x_nominal, nx));
}

/* ---- Co-Simulation ---- */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
  (void)vr; (void)nvr; (void)order; (void)value;
  return unsupported(c, "fmi2SetRealInputDerivatives (canInterpolateInputs=false)");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
  (void)vr; (void)nvr; (void)order; (void)value;
  return unsupported(c, "fmi2GetRealOutputDerivatives (maxOutputDerivativeOrder=0)");
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
  int rc;
  CHECK("fmi2DoStep", B(PH_STEP));
  ONLY(FMU_CS, "fmi2DoStep");
  (void)noSetFMUStatePriorToCurrentPoint;
  rc = fmu_do_step(m, currentCommunicationPoint, communicationStepSize);
  if (rc != FMU_OK) m->phase = PH_ERROR;
  return st(rc);
}

fmi2Status fmi2CancelStep(fmi2Component c) { return unsupported(c, "fmi2CancelStep (doStep is synchronous)"); }

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
  (void)s; (void)value;
  return unsupported(c, "fmi2GetStatus (doStep is synchronous)");
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
  fmu_inst *m = (fmu_inst *)c;
  if (!m || !value) return fmi2Error;
  if (s == fmi2LastSuccessfulTime) {
    *value = m->t;
    return fmi2OK;
  }
  return unsupported(c, "fmi2GetRealStatus for this status kind");
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
  (void)s; (void)value;
  return unsupported(c, "fmi2GetIntegerStatus");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
  (void)s; (void)value;
  return unsupported(c, "fmi2GetBooleanStatus");
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
  (void)s; (void)value;
  return unsupported(c, "fmi2GetStringStatus");
}
