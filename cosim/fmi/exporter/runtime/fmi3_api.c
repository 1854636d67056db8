/*
 * fmi3_api.c -- the FMI 3.0 layer of an exported cosim FMU (Model Exchange and Co-Simulation).
 * Strict: every call is checked against the FMI 3.0 state machine and its arguments; unsupported
 * features (clocks, scheduled execution, configuration mode, adjoint and output derivatives, CS event
 * mode) exist as functions that return fmi3Error with a message.
 */
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "fmu_model.h"

typedef struct {
  fmi3InstanceEnvironment env;
  fmi3LogMessageCallback logMessage;
} api3;

static void logger3(void *inst, int status, const char *category, const char *message) {
  fmu_inst *m = (fmu_inst *)inst;
  api3 *a = (api3 *)m->api;
  if (a && a->logMessage) a->logMessage(a->env, (fmi3Status)status, category, message);
}

#define B(ph) FMU_PHASE_BIT(ph)
#define ANY_BUT_ERROR FMU_ANY_BUT_ERROR
#define CHECK(f, mask) \
  fmu_inst *m = (fmu_inst *)instance; \
  if (!fmu_allowed(m, f, mask)) return fmi3Error;
#define ONLY(kind_, f) \
  if (!fmu_kind_is(m, (kind_), f)) return fmi3Error;

static fmi3Status st(int s) { return (fmi3Status)s; }

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
  CHECK("fmi3SetDebugLogging", ANY_BUT_ERROR | B(PH_ERROR));
  (void)nCategories; (void)categories;
  m->logging = loggingOn ? 1 : 0;
  return fmi3OK;
}

static fmi3Instance instantiate(fmu_kind kind, fmi3String instanceName, fmi3String token, fmi3Boolean loggingOn,
                                fmi3InstanceEnvironment env, fmi3LogMessageCallback logMessage) {
  fmu_inst *m;
  api3 *a;
  if (!token || strcmp(token, fmu_token) != 0) {
    if (logMessage)
      logMessage(env, fmi3Error, "logStatusError", "instantiation token does not match this FMU's");
    return NULL;
  }
  m = fmu_new(kind, instanceName);
  a = (api3 *)calloc(1, sizeof(api3));
  if (!m || !a) {
    fmu_free(m);
    free(a);
    if (logMessage) logMessage(env, fmi3Error, "logStatusError", "out of memory");
    return NULL;
  }
  a->env = env;
  a->logMessage = logMessage;
  m->api = a;
  m->log = logger3;
  m->logging = loggingOn ? 1 : 0;
  return m;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
  (void)resourcePath; (void)visible;
  return instantiate(FMU_ME, instanceName, instantiationToken, loggingOn, instanceEnvironment, logMessage);
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
  (void)resourcePath; (void)visible; (void)earlyReturnAllowed; (void)requiredIntermediateVariables;
  (void)intermediateUpdate;
  if (eventModeUsed || nRequiredIntermediateVariables > 0) {
    if (logMessage)
      logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                 "this FMU handles events inside doStep (hasEventMode=false) and has no intermediate variables");
    return NULL;
  }
  return instantiate(FMU_CS, instanceName, instantiationToken, loggingOn, instanceEnvironment, logMessage);
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
  (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
  (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
  if (logMessage)
    logMessage(instanceEnvironment, fmi3Error, "logStatusError", "Scheduled Execution is not supported");
  return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) {
  fmu_inst *m = (fmu_inst *)instance;
  if (!m) return;
  free(m->api);
  m->api = NULL;
  fmu_free(m);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
  CHECK("fmi3EnterInitializationMode", B(PH_INSTANTIATED));
  (void)toleranceDefined; (void)tolerance;   /* CS runs at the scene's rtol (see the model description) */
  return st(fmu_enter_init(m, startTime, stopTimeDefined ? 1 : 0, stopTime));
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
  CHECK("fmi3ExitInitializationMode", B(PH_INIT));
  return st(fmu_exit_init(m));
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
  CHECK("fmi3EnterEventMode", B(PH_CONT) | B(PH_EVENT));
  ONLY(FMU_ME, "fmi3EnterEventMode");
  m->phase = PH_EVENT;
  return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
  CHECK("fmi3Terminate", B(PH_EVENT) | B(PH_CONT) | B(PH_STEP) | B(PH_INIT));
  m->phase = PH_TERMINATED;
  return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance) {
  CHECK("fmi3Reset", ANY_BUT_ERROR | B(PH_ERROR));
  fmu_reset(m);
  return fmi3OK;
}

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Float64 values[], size_t nValues) {
  CHECK("fmi3GetFloat64", ANY_BUT_ERROR | B(PH_ERROR));
  if (nValues != nValueReferences) {
    fmu_logf(m, FMU_ERROR, "logStatusError", "fmi3GetFloat64: %zu values for %zu scalar variables", nValues,
             nValueReferences);
    return fmi3Error;
  }
  return st(fmu_get_real(m, valueReferences, nValueReferences, values));
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Float64 values[], size_t nValues) {
  CHECK("fmi3SetFloat64", B(PH_INSTANTIATED) | B(PH_INIT) | B(PH_EVENT) | B(PH_CONT) | B(PH_STEP));
  if (nValues != nValueReferences) {
    fmu_logf(m, FMU_ERROR, "logStatusError", "fmi3SetFloat64: %zu values for %zu scalar variables", nValues,
             nValueReferences);
    return fmi3Error;
  }
  return st(fmu_set_real(m, valueReferences, nValueReferences, values));
}

/* the discrete outputs: modes as Boolean, counters as Int64 (read through fmu_get_discrete) */
static fmi3Status get_discrete(fmi3Instance instance, int type, const char *f, const fmi3ValueReference vr[],
                               size_t nvr, fmi3Int64 *ints, fmi3Boolean *bools, size_t nValues) {
  long long buf[64];
  size_t k0, k;
  CHECK(f, ANY_BUT_ERROR | B(PH_ERROR));
  if (nValues != nvr) {
    fmu_logf(m, FMU_ERROR, "logStatusError", "%s: %zu values for %zu scalar variables", f, nValues, nvr);
    return fmi3Error;
  }
  if (nvr > 0 && (!vr || (!ints && !bools))) return fmi3Error;
  for (k0 = 0; k0 < nvr; k0 += 64) {
    size_t n = nvr - k0 < 64 ? nvr - k0 : 64;
    fmi3Status s = st(fmu_get_discrete(m, type, f, vr + k0, n, buf));
    if (s != fmi3OK) return s;
    for (k = 0; k < n; k++) {
      if (ints) ints[k0 + k] = (fmi3Int64)buf[k];
      else bools[k0 + k] = buf[k] != 0;
    }
  }
  return fmi3OK;
}

fmi3Status fmi3GetInt64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        fmi3Int64 values[], size_t nValues) {
  return get_discrete(instance, VT_INTEGER, "fmi3GetInt64", valueReferences, nValueReferences, values, NULL,
                      nValues);
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Boolean values[], size_t nValues) {
  return get_discrete(instance, VT_BOOLEAN, "fmi3GetBoolean", valueReferences, nValueReferences, NULL, values,
                      nValues);
}

/* no variables of the other types, and none of any type but Float64 can be set */
#define NO_VARIABLES(name, ctype, qual)                                                                    \
  fmi3Status name(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, \
                  qual ctype values[], size_t nValues) {                                                  \
    CHECK(#name, ANY_BUT_ERROR | B(PH_ERROR));                                                             \
    (void)valueReferences; (void)values; (void)nValues;                                                   \
    if (nValueReferences == 0) return fmi3OK;                                                             \
    fmu_logf(m, FMU_ERROR, "logStatusError", "%s: no variable of this FMU is accessed with this function (vr %u)", #name, \
             valueReferences[0]);                                                                         \
    return fmi3Error;                                                                                     \
  }
NO_VARIABLES(fmi3GetFloat32, fmi3Float32, )
NO_VARIABLES(fmi3GetInt8, fmi3Int8, )
NO_VARIABLES(fmi3GetUInt8, fmi3UInt8, )
NO_VARIABLES(fmi3GetInt16, fmi3Int16, )
NO_VARIABLES(fmi3GetUInt16, fmi3UInt16, )
NO_VARIABLES(fmi3GetInt32, fmi3Int32, )
NO_VARIABLES(fmi3GetUInt32, fmi3UInt32, )
NO_VARIABLES(fmi3GetUInt64, fmi3UInt64, )
NO_VARIABLES(fmi3GetString, fmi3String, )
NO_VARIABLES(fmi3SetFloat32, fmi3Float32, const)
NO_VARIABLES(fmi3SetInt8, fmi3Int8, const)
NO_VARIABLES(fmi3SetUInt8, fmi3UInt8, const)
NO_VARIABLES(fmi3SetInt16, fmi3Int16, const)
NO_VARIABLES(fmi3SetUInt16, fmi3UInt16, const)
NO_VARIABLES(fmi3SetInt32, fmi3Int32, const)
NO_VARIABLES(fmi3SetUInt32, fmi3UInt32, const)
NO_VARIABLES(fmi3SetInt64, fmi3Int64, const)
NO_VARIABLES(fmi3SetUInt64, fmi3UInt64, const)
NO_VARIABLES(fmi3SetBoolean, fmi3Boolean, const)
NO_VARIABLES(fmi3SetString, fmi3String, const)

static fmi3Status unsupported(fmi3Instance instance, const char *what) {
  fmu_inst *m = (fmu_inst *)instance;
  if (m) fmu_logf(m, FMU_ERROR, "logStatusError", "%s is not supported by this FMU", what);
  return fmi3Error;
}

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues) {
  (void)valueReferences; (void)valueSizes; (void)values; (void)nValues;
  return nValueReferences == 0 && instance ? fmi3OK : unsupported(instance, "fmi3GetBinary (no Binary variables)");
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues) {
  (void)valueReferences; (void)valueSizes; (void)values; (void)nValues;
  return nValueReferences == 0 && instance ? fmi3OK : unsupported(instance, "fmi3SetBinary (no Binary variables)");
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        fmi3Clock values[]) {
  (void)valueReferences; (void)nValueReferences; (void)values;
  return unsupported(instance, "fmi3GetClock (no clocks)");
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        const fmi3Clock values[]) {
  (void)valueReferences; (void)nValueReferences; (void)values;
  return unsupported(instance, "fmi3SetClock (no clocks)");
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference,
                                               size_t *nDependencies) {
  (void)valueReference; (void)nDependencies;
  return unsupported(instance, "fmi3GetNumberOfVariableDependencies (dependencies are in the model description)");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies) {
  (void)dependent; (void)elementIndicesOfDependent; (void)independents; (void)elementIndicesOfIndependents;
  (void)dependencyKinds; (void)nDependencies;
  return unsupported(instance, "fmi3GetVariableDependencies (dependencies are in the model description)");
}

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
  fmu_state *s;
  CHECK("fmi3GetFMUState", ANY_BUT_ERROR | B(PH_ERROR));
  if (!FMUState) return fmi3Error;
  s = fmu_state_get(m, (fmu_state *)*FMUState);
  if (!s) return fmi3Error;
  *FMUState = s;
  return fmi3OK;
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
  CHECK("fmi3SetFMUState", ANY_BUT_ERROR | B(PH_ERROR));
  if (!FMUState) {
    fmu_logf(m, FMU_ERROR, "logStatusError", "fmi3SetFMUState: no state given");
    return fmi3Error;
  }
  return st(fmu_state_set(m, (const fmu_state *)FMUState));
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
  if (!instance) return fmi3Error;
  if (FMUState) {
    fmu_state_free((fmu_state *)*FMUState);
    *FMUState = NULL;
  }
  return fmi3OK;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size) {
  CHECK("fmi3SerializedFMUStateSize", ANY_BUT_ERROR | B(PH_ERROR));
  (void)FMUState;
  if (!size) return fmi3Error;
  *size = fmu_state_size();
  return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[],
                                 size_t size) {
  CHECK("fmi3SerializeFMUState", ANY_BUT_ERROR | B(PH_ERROR));
  if (!FMUState || !serializedState || fmu_state_serialize((const fmu_state *)FMUState, (char *)serializedState, size) != 0) {
    fmu_logf(m, FMU_ERROR, "logStatusError", "fmi3SerializeFMUState: buffer of %zu bytes, need %zu", size,
             fmu_state_size());
    return fmi3Error;
  }
  return fmi3OK;
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState) {
  fmu_state *s;
  CHECK("fmi3DeserializeFMUState", ANY_BUT_ERROR | B(PH_ERROR));
  if (!serializedState || !FMUState) return fmi3Error;
  s = fmu_state_deserialize(m, (const char *)serializedState, size);
  if (!s) return fmi3Error;
  if (*FMUState) fmu_state_free((fmu_state *)*FMUState);
  *FMUState = s;
  return fmi3OK;
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                        size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
  CHECK("fmi3GetDirectionalDerivative", B(PH_INIT) | B(PH_EVENT) | B(PH_CONT) | B(PH_STEP) | B(PH_TERMINATED));
  if (nSeed != nKnowns || nSensitivity != nUnknowns) {
    fmu_logf(m, FMU_ERROR, "logStatusError", "fmi3GetDirectionalDerivative: %zu seeds for %zu knowns, %zu "
             "sensitivities for %zu unknowns", nSeed, nKnowns, nSensitivity, nUnknowns);
    return fmi3Error;
  }
  return st(fmu_directional(m, unknowns, nUnknowns, knowns, nKnowns, seed, sensitivity));
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                    size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
  (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity;
  (void)nSensitivity;
  return unsupported(instance, "fmi3GetAdjointDerivative (providesAdjointDerivatives=false)");
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) { return unsupported(instance, "Configuration Mode"); }
fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) { return unsupported(instance, "Configuration Mode"); }

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[]) {
  (void)valueReferences; (void)nValueReferences; (void)intervals; (void)qualifiers;
  return unsupported(instance, "clock intervals");
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[]) {
  (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions; (void)qualifiers;
  return unsupported(instance, "clock intervals");
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, fmi3Float64 shifts[]) {
  (void)valueReferences; (void)nValueReferences; (void)shifts;
  return unsupported(instance, "clock shifts");
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[]) {
  (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
  return unsupported(instance, "clock shifts");
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, const fmi3Float64 intervals[]) {
  (void)valueReferences; (void)nValueReferences; (void)intervals;
  return unsupported(instance, "clock intervals");
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[]) {
  (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
  return unsupported(instance, "clock intervals");
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, const fmi3Float64 shifts[]) {
  (void)valueReferences; (void)nValueReferences; (void)shifts;
  return unsupported(instance, "clock shifts");
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
  (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
  return unsupported(instance, "clock shifts");
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
  return unsupported(instance, "fmi3EvaluateDiscreteStates (no clocks)");
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
  int changed = 0, rc, next_defined = 0;
  double next_time = 0.0;
  CHECK("fmi3UpdateDiscreteStates", B(PH_EVENT));
  ONLY(FMU_ME, "fmi3UpdateDiscreteStates");
  rc = fmu_update_discrete(m, &changed, &next_defined, &next_time);
  if (discreteStatesNeedUpdate) *discreteStatesNeedUpdate = fmi3False;
  if (terminateSimulation) *terminateSimulation = fmi3False;
  if (nominalsOfContinuousStatesChanged) *nominalsOfContinuousStatesChanged = fmi3False;
  if (valuesOfContinuousStatesChanged) *valuesOfContinuousStatesChanged = changed ? fmi3True : fmi3False;
  if (nextEventTimeDefined) *nextEventTimeDefined = next_defined ? fmi3True : fmi3False;
  if (nextEventTime) *nextEventTime = next_time;
  return st(rc);
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
  CHECK("fmi3EnterContinuousTimeMode", B(PH_EVENT));
  ONLY(FMU_ME, "fmi3EnterContinuousTimeMode");
  m->phase = PH_CONT;
  return fmi3OK;
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation) {
  CHECK("fmi3CompletedIntegratorStep", B(PH_CONT));
  (void)noSetFMUStatePriorToCurrentPoint;
  if (enterEventMode) *enterEventMode = fmi3False;
  if (terminateSimulation) *terminateSimulation = fmi3False;
  return fmi3OK;
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
  CHECK("fmi3SetTime", B(PH_EVENT) | B(PH_CONT));
  ONLY(FMU_ME, "fmi3SetTime");
  return st(fmu_set_time(m, time));
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
  CHECK("fmi3SetContinuousStates", B(PH_EVENT) | B(PH_CONT));
  ONLY(FMU_ME, "fmi3SetContinuousStates");
  return st(fmu_set_states(m, continuousStates, nContinuousStates));
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates) {
  CHECK("fmi3GetContinuousStateDerivatives", B(PH_INIT) | B(PH_EVENT) | B(PH_CONT) | B(PH_TERMINATED));
  ONLY(FMU_ME, "fmi3GetContinuousStateDerivatives");
  return st(fmu_get_derivatives(m, derivatives, nContinuousStates));
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators) {
  CHECK("fmi3GetEventIndicators", B(PH_INIT) | B(PH_EVENT) | B(PH_CONT) | B(PH_TERMINATED));
  ONLY(FMU_ME, "fmi3GetEventIndicators");
  return st(fmu_get_indicators(m, eventIndicators, nEventIndicators));
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[], size_t nContinuousStates) {
  CHECK("fmi3GetContinuousStates", B(PH_INIT) | B(PH_EVENT) | B(PH_CONT) | B(PH_TERMINATED));
  ONLY(FMU_ME, "fmi3GetContinuousStates");
  return st(fmu_get_states(m, continuousStates, nContinuousStates));
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[], size_t nContinuousStates) {
  CHECK("fmi3GetNominalsOfContinuousStates", ANY_BUT_ERROR);
  ONLY(FMU_ME, "fmi3GetNominalsOfContinuousStates");
  return st(fmu_get_nominals(m, nominals, nContinuousStates));
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators) {
  CHECK("fmi3GetNumberOfEventIndicators", ANY_BUT_ERROR);
  if (!nEventIndicators) return fmi3Error;
  *nEventIndicators = (size_t)fmu_n_events;
  return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates) {
  CHECK("fmi3GetNumberOfContinuousStates", ANY_BUT_ERROR);
  if (!nContinuousStates) return fmi3Error;
  *nContinuousStates = (size_t)fmu_n_states;
  return fmi3OK;
}

fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
  return unsupported(instance, "fmi3EnterStepMode (hasEventMode=false: events are handled inside doStep)");
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, const fmi3Int32 orders[], fmi3Float64 values[],
                                    size_t nValues) {
  (void)valueReferences; (void)nValueReferences; (void)orders; (void)values; (void)nValues;
  return unsupported(instance, "fmi3GetOutputDerivatives (maxOutputDerivativeOrder=0)");
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime) {
  int rc;
  CHECK("fmi3DoStep", B(PH_STEP));
  ONLY(FMU_CS, "fmi3DoStep");
  (void)noSetFMUStatePriorToCurrentPoint;
  rc = fmu_do_step(m, currentCommunicationPoint, communicationStepSize);
  if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
  if (terminateSimulation) *terminateSimulation = fmi3False;
  if (earlyReturn) *earlyReturn = fmi3False;
  if (lastSuccessfulTime) *lastSuccessfulTime = m->t;
  if (rc != FMU_OK) m->phase = PH_ERROR;
  return st(rc);
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
  (void)clockReference; (void)activationTime;
  return unsupported(instance, "fmi3ActivateModelPartition (Scheduled Execution)");
}
