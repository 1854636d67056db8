/* Van der Pol with an input: x1' = x2, x2' = mu (1 - x1^2) x2 - x1 + u, output y = x1; exact
   directional derivatives; an event indicator x1 (logged crossings, no change). */
#define NR 8
#define NI 0
#define NB 0
#define NX 2
#define NZ 1
#define HAS_DD 1
#define TOKEN "{cosim-test-vanderpol}"
static const unsigned X_VR[NX] = {1, 3}, DX_VR[NX] = {2, 4};
#include "frame.h"
#include "marker.h"

static void model_start(Model *m) { m->r[1] = 2.0; m->r[3] = 0.0; m->r[5] = 0.0; m->r[7] = 1.0; }
static void model_calc(Model *m) {
  double x1 = m->r[1], x2 = m->r[3], mu = m->r[7];
  m->r[2] = x2;
  m->r[4] = mu * (1.0 - x1 * x1) * x2 - x1 + m->r[5];
  m->r[6] = x1;
}
static void model_z(Model *m, double *z) { z[0] = m->r[1]; }
static int model_event(Model *m, int *changed) { (void)m; (void)changed; return 0; }
static double model_dd(Model *m, unsigned u, unsigned k) {
  double x1 = m->r[1], x2 = m->r[3], mu = m->r[7];
  if (u == 2) return k == 3 ? 1.0 : 0.0;
  if (u == 4) return k == 1 ? -2.0 * mu * x1 * x2 - 1.0 : k == 3 ? mu * (1.0 - x1 * x1) : k == 5 ? 1.0 : 0.0;
  if (u == 6) return k == 1 ? 1.0 : 0.0;
  return 0.0;
}
