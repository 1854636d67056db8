/* A bouncing ball: h' = v, v' = -g; at h = 0 falling, v := -e v (a state event with a state reset).
   Closed form: the impacts t1 = sqrt(2 h0 / g), then flights of 2 e^k v1 / g. */
#define NR 7
#define NI 0
#define NB 0
#define NX 2
#define NZ 1
#define HAS_DD 0
#define TOKEN "{cosim-test-bouncing}"
static const unsigned X_VR[NX] = {1, 3}, DX_VR[NX] = {2, 4};
#include "frame.h"
#include "marker.h"

static void model_start(Model *m) { m->r[1] = 1.0; m->r[3] = 0.0; m->r[5] = 9.81; m->r[6] = 0.7; }
static void model_calc(Model *m) { m->r[2] = m->r[3]; m->r[4] = -m->r[5]; }
static void model_z(Model *m, double *z) { z[0] = m->r[1]; }
static int model_event(Model *m, int *changed) {
  if (m->r[1] <= 0.0 && m->r[3] < 0.0) {
    m->r[1] = 0.0;
    m->r[3] = -m->r[6] * m->r[3];
    *changed = 1;
  }
  return 0;
}
