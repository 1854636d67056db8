/*
 * host.c -- a small FMI 3.0 host with no Python, for the FMU export tests.
 *
 *   host BINARY.so TOKEN cs|me STOP STEP VR... [--input VR T0 V0 T1 V1 ...]
 *
 * dlopens the FMU's binary, instantiates it, initialises it, then either steps it (Co-Simulation,
 * fmi3DoStep every STEP) or integrates it (Model Exchange: classical Runge-Kutta 4 with step STEP,
 * state events located by bisection on the event indicators to 1e-12 s, the FMI event iteration,
 * restart after the event), and prints "t,v1,v2,..." for the value references VR at every multiple
 * of STEP and at every event. An optional input is a piecewise-linear table applied before each
 * evaluation. Exit status 0 on success, 1 on any FMI error (reported on stderr).
 */
#include <dlfcn.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3FunctionTypes.h"

#define LOAD(name) name##TYPE *name = (name##TYPE *)dlsym(lib, #name); \
  if (!name) { fprintf(stderr, "missing %s\n", #name); return 1; }
#define OK(call) do { if ((call) > fmi3Warning) { fprintf(stderr, "FMI error in %s (line %d)\n", #call, __LINE__); return 1; } } while (0)

static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message) {
  (void)env;
  if (status > fmi3OK) fprintf(stderr, "[%d] %s: %s\n", (int)status, category, message);
}

static int n_in = 0, in_vr = -1;
static double in_t[4096], in_v[4096];
static double input_at(double t) {
  int k;
  if (t <= in_t[0]) return in_v[0];
  for (k = 1; k < n_in; k++)
    if (t <= in_t[k]) return in_v[k - 1] + (in_v[k] - in_v[k - 1]) * (t - in_t[k - 1]) / (in_t[k] - in_t[k - 1]);
  return in_v[n_in - 1];
}

int main(int argc, char **argv) {
  void *lib;
  fmi3Instance inst;
  fmi3ValueReference vrs[64];
  int nvr = 0, k, me, nx = 0, nz = 0;
  double stop, step, t = 0.0, vals[64];
  size_t sx = 0, sz = 0;
  if (argc < 6) { fprintf(stderr, "usage: host BINARY TOKEN cs|me STOP STEP VR...\n"); return 2; }
  me = strcmp(argv[3], "me") == 0;
  stop = atof(argv[4]);
  step = atof(argv[5]);
  for (k = 6; k < argc; k++) {
    if (strcmp(argv[k], "--input") == 0) {
      in_vr = atoi(argv[++k]);
      for (k++; k + 1 < argc && n_in < 4096; k += 2) { in_t[n_in] = atof(argv[k]); in_v[n_in++] = atof(argv[k + 1]); }
      break;
    }
    vrs[nvr++] = (fmi3ValueReference)atoi(argv[k]);
  }
  lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
  if (!lib) { fprintf(stderr, "dlopen: %s\n", dlerror()); return 1; }
  {
    LOAD(fmi3InstantiateModelExchange) LOAD(fmi3InstantiateCoSimulation) LOAD(fmi3EnterInitializationMode)
    LOAD(fmi3ExitInitializationMode) LOAD(fmi3GetFloat64) LOAD(fmi3SetFloat64) LOAD(fmi3DoStep) LOAD(fmi3Terminate)
    LOAD(fmi3FreeInstance) LOAD(fmi3UpdateDiscreteStates) LOAD(fmi3EnterContinuousTimeMode) LOAD(fmi3EnterEventMode)
    LOAD(fmi3GetNumberOfContinuousStates) LOAD(fmi3GetNumberOfEventIndicators) LOAD(fmi3GetContinuousStates)
    LOAD(fmi3SetContinuousStates) LOAD(fmi3GetContinuousStateDerivatives) LOAD(fmi3GetEventIndicators) LOAD(fmi3SetTime)
    fmi3ValueReference ivr = (fmi3ValueReference)in_vr;
    double u;
#define SET_INPUT(tt) do { if (in_vr >= 0) { u = input_at(tt); OK(fmi3SetFloat64(inst, &ivr, 1, &u, 1)); } } while (0)
#define PRINT(tt) do { OK(fmi3GetFloat64(inst, vrs, (size_t)nvr, vals, (size_t)nvr)); printf("%.17g", (tt)); \
    for (k = 0; k < nvr; k++) { printf(",%.17g", vals[k]); } printf("\n"); } while (0)
    if (me) inst = fmi3InstantiateModelExchange("host", argv[2], NULL, fmi3False, fmi3False, NULL, logger);
    else inst = fmi3InstantiateCoSimulation("host", argv[2], NULL, fmi3False, fmi3False, fmi3False, fmi3False, NULL, 0,
                                            NULL, logger, NULL);
    if (!inst) { fprintf(stderr, "instantiation failed\n"); return 1; }
    OK(fmi3EnterInitializationMode(inst, fmi3False, 0.0, 0.0, fmi3True, stop));
    SET_INPUT(0.0);
    OK(fmi3ExitInitializationMode(inst));
    if (!me) {
      long i, n = (long)floor(stop / step + 0.5);
      PRINT(0.0);
      for (i = 0; i < n; i++) {
        fmi3Boolean ev, term, early;
        double last;
        double next = (double)(i + 1) * step;   /* communication points k * step, as fmpy's */
        SET_INPUT(t);
        OK(fmi3DoStep(inst, t, next - t, fmi3True, &ev, &term, &early, &last));
        t = next;
        PRINT(t);
      }
    } else {
      fmi3Boolean need = fmi3True, term, nom, vals_changed, next_def;
      double next_t, *x, *x0, *k1, *k2, *k3, *k4, *xt, *z0, *z1;
      long i, n = (long)floor(stop / step + 0.5);
      while (need) OK(fmi3UpdateDiscreteStates(inst, &need, &term, &nom, &vals_changed, &next_def, &next_t));
      OK(fmi3EnterContinuousTimeMode(inst));
      OK(fmi3GetNumberOfContinuousStates(inst, &sx));
      OK(fmi3GetNumberOfEventIndicators(inst, &sz));
      nx = (int)sx; nz = (int)sz;
      x = calloc(sx + 1, sizeof(double)); x0 = calloc(sx + 1, sizeof(double)); xt = calloc(sx + 1, sizeof(double));
      k1 = calloc(sx + 1, sizeof(double)); k2 = calloc(sx + 1, sizeof(double)); k3 = calloc(sx + 1, sizeof(double));
      k4 = calloc(sx + 1, sizeof(double)); z0 = calloc(sz + 1, sizeof(double)); z1 = calloc(sz + 1, sizeof(double));
      OK(fmi3GetContinuousStates(inst, x, sx));
#define RHS(tt, xx, kk) do { OK(fmi3SetTime(inst, (tt))); SET_INPUT(tt); OK(fmi3SetContinuousStates(inst, (xx), sx)); \
    OK(fmi3GetContinuousStateDerivatives(inst, (kk), sx)); } while (0)
#define RK4(ta, xa, h, xb) do { int j_; RHS(ta, xa, k1); for (j_ = 0; j_ < nx; j_++) xt[j_] = xa[j_] + 0.5 * (h) * k1[j_]; \
    RHS((ta) + 0.5 * (h), xt, k2); for (j_ = 0; j_ < nx; j_++) xt[j_] = xa[j_] + 0.5 * (h) * k2[j_]; \
    RHS((ta) + 0.5 * (h), xt, k3); for (j_ = 0; j_ < nx; j_++) xt[j_] = xa[j_] + (h) * k3[j_]; \
    RHS((ta) + (h), xt, k4); for (j_ = 0; j_ < nx; j_++) xb[j_] = xa[j_] + (h) / 6.0 * (k1[j_] + 2 * k2[j_] + 2 * k3[j_] + k4[j_]); } while (0)
#define INDICATORS(tt, xx, zz) do { OK(fmi3SetTime(inst, (tt))); SET_INPUT(tt); OK(fmi3SetContinuousStates(inst, (xx), sx)); \
    OK(fmi3GetEventIndicators(inst, (zz), sz)); } while (0)
      PRINT(0.0);
      for (i = 0; i < n; i++) {
        double ta = t, tb = (double)(i + 1) * step;
        int crossed = 0, j;
        for (;;) {
          memcpy(x0, x, sizeof(double) * sx);
          INDICATORS(ta, x0, z0);
          RK4(ta, x0, tb - ta, x);
          INDICATORS(tb, x, z1);
          crossed = 0;
          for (j = 0; j < nz; j++) if ((z0[j] < 0) != (z1[j] < 0)) crossed = 1;
          if (!crossed) break;
          { /* bisection for the first crossing inside (ta, tb] */
            double lo = ta, hi = tb;
            while (hi - lo > 1e-12) {
              double mid = 0.5 * (lo + hi);
              int c = 0;
              RK4(ta, x0, mid - ta, x);
              INDICATORS(mid, x, z1);
              for (j = 0; j < nz; j++) if ((z0[j] < 0) != (z1[j] < 0)) c = 1;
              if (c) hi = mid; else lo = mid;
            }
            RK4(ta, x0, hi - ta, x);
            OK(fmi3SetTime(inst, hi)); SET_INPUT(hi); OK(fmi3SetContinuousStates(inst, x, sx));
            PRINT(hi);
            OK(fmi3EnterEventMode(inst));
            need = fmi3True;
            while (need) OK(fmi3UpdateDiscreteStates(inst, &need, &term, &nom, &vals_changed, &next_def, &next_t));
            OK(fmi3EnterContinuousTimeMode(inst));
            if (vals_changed) OK(fmi3GetContinuousStates(inst, x, sx));
            PRINT(hi);
            ta = hi;
            if (tb - ta <= 1e-12) break;
          }
        }
        t = tb;
        OK(fmi3SetTime(inst, t)); SET_INPUT(t); OK(fmi3SetContinuousStates(inst, x, sx));
        PRINT(t);
      }
    }
    OK(fmi3Terminate(inst));
    fmi3FreeInstance(inst);
  }
  return 0;
}
