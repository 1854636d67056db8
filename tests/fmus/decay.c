/* An fmi-ls-dae FMU: x' = -a with the algebraic a and the residual r = a - k x (DAE mode, the
   Boolean dae set by the importer); in ODE mode the FMU computes a = k x itself.
   Closed form: x = x0 exp(-k t), a = k x. */
#define NR 6
#define NI 0
#define NB 1
#define NX 1
#define NZ 0
#define HAS_DD 1
#define TOKEN "{cosim-test-decay}"
static const unsigned X_VR[NX] = {1}, DX_VR[NX] = {2};
#include "frame.h"
#include "marker.h"

static void model_start(Model *m) { m->r[1] = 1.0; m->r[3] = 2.0; m->r[5] = 2.0; m->b[0] = 0; }
static void model_calc(Model *m) {
  if (!m->b[0]) m->r[3] = m->r[5] * m->r[1];
  m->r[2] = -m->r[3];
  m->r[4] = m->r[3] - m->r[5] * m->r[1];
}
static void model_z(Model *m, double *z) { (void)m; (void)z; }
static int model_event(Model *m, int *changed) { (void)m; (void)changed; return 0; }
static double model_dd(Model *m, unsigned u, unsigned k) {
  if (u == 2) return k == 3 ? -1.0 : (k == 1 && !m->b[0]) ? -m->r[5] : 0.0;
  if (u == 4) return k == 3 ? 1.0 : k == 1 ? -m->r[5] : 0.0;
  return 0.0;
}
