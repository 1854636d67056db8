/* An FMU whose output is not a number: x' = -x (x0 = 1), output y = sqrt(x - c) with the parameter
   c = 2 by default, so y is NaN from the start (c < 1: finite until x falls below c, at t = -ln c).
   For the importer's refusal of a non-finite output (tests/fmi/test_fmu_import_roundtrip.py). */
#include <math.h>
#define NR 5
#define NI 0
#define NB 0
#define NX 1
#define NZ 0
#define HAS_DD 0
#define TOKEN "{cosim-test-nanout}"
static const unsigned X_VR[NX] = {1}, DX_VR[NX] = {2};
#include "frame.h"
#include "marker.h"

static void model_start(Model *m) { m->r[1] = 1.0; m->r[4] = 2.0; }
static void model_calc(Model *m) {
  m->r[2] = -m->r[1];
  m->r[3] = sqrt(m->r[1] - m->r[4]);
}
static void model_z(Model *m, double *z) { (void)m; (void)z; }
static int model_event(Model *m, int *changed) { (void)m; (void)changed; return 0; }
