/* A damped oscillator driven by an input: x1' = x2, x2' = -k x1 - c x2 + u, output y = x1 in kPa
   (x1 is in kPa too). Closed form for a constant u from rest:
   x1 = u/k (1 - exp(-s t) (cos(w t) + s/w sin(w t))), s = c/2, w = sqrt(k - s^2). Exact partials. */
#define NR 9
#define NI 0
#define NB 0
#define NX 2
#define NZ 0
#define HAS_DD 1
#define TOKEN "{cosim-test-linear}"
static const unsigned X_VR[NX] = {1, 3}, DX_VR[NX] = {2, 4};
#include "frame.h"
#include "marker.h"

static void model_start(Model *m) { m->r[5] = 1.0; m->r[7] = 4.0; m->r[8] = 0.4; }
static void model_calc(Model *m) {
  m->r[2] = m->r[3];
  m->r[4] = -m->r[7] * m->r[1] - m->r[8] * m->r[3] + m->r[5];
  m->r[6] = m->r[1];
}
static void model_z(Model *m, double *z) { (void)m; (void)z; }
static int model_event(Model *m, int *changed) { (void)m; (void)changed; return 0; }
static double model_dd(Model *m, unsigned u, unsigned k) {
  if (u == 2) return k == 3 ? 1.0 : 0.0;
  if (u == 4) return k == 1 ? -m->r[7] : k == 3 ? -m->r[8] : k == 5 ? 1.0 : 0.0;
  if (u == 6) return k == 1 ? 1.0 : 0.0;
  return 0.0;
}
