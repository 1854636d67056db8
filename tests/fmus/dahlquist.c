/* Dahlquist's test equation x' = -lambda x, x(0) = 1, output x. Co-Simulation takes one explicit
   Euler step per communication step (H_INT is huge), so after n steps of h: x = (1 - lambda h)^n
   exactly (h = 0.1, lambda = 1: x(10) = 0.9^100); Model Exchange: x = exp(-lambda t). The Int32
   parameter stop_at (when positive) asks the importer to terminate once t >= stop_at. */
#define NR 4
#define NI 1
#define NB 0
#define NX 1
#define NZ 0
#define HAS_DD 0
#define H_INT 1e9
#define CS_EULER 1
#define TOKEN "{cosim-test-dahlquist}"
static const unsigned X_VR[NX] = {1}, DX_VR[NX] = {2};
#define MODEL_TERMINATE(m) ((m)->i[0] > 0 && (m)->r[0] >= (m)->i[0] - 1e-9)
#include "frame.h"
#include "marker.h"

static void model_start(Model *m) {
  m->r[1] = 1.0; m->r[3] = 1.0; m->i[0] = 0;
  m->next_defined = 0;
}
static void model_calc(Model *m) { m->r[2] = -m->r[3] * m->r[1]; }
static void model_z(Model *m, double *z) { (void)m; (void)z; }
static int model_event(Model *m, int *changed) { (void)m; (void)changed; return 0; }
