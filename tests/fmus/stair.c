/* A time-event staircase: y steps by 1 at t = 1, 2, 3, ... (nextEventTime), x' = y.
   Closed form on [k, k+1): y = k, x = k (k - 1) / 2 + k (t - k). The integer parameter
   extra_rounds makes every event ask for that many more rounds of the event iteration; after
   t = fail_after (when positive) its getters return Error (a failing FMU). */
#define NR 5
#define NI 2
#define NB 0
#define NX 1
#define NZ 0
#define HAS_DD 0
#define TOKEN "{cosim-test-stair}"
static const unsigned X_VR[NX] = {1}, DX_VR[NX] = {2};
#define MODEL_FAILS(m) ((m)->r[4] > 0.0 && (m)->r[0] > (m)->r[4])
#include "frame.h"
#include "marker.h"

static void model_start(Model *m) { m->r[1] = 0.0; m->r[3] = 0.0; m->next_defined = 1; m->next_event = 1.0; }
static void model_calc(Model *m) { m->r[2] = m->r[3]; }
static void model_z(Model *m, double *z) { (void)m; (void)z; }
static int model_event(Model *m, int *changed) {
  (void)changed;
  if (m->i[1] > 0) return --m->i[1] > 0;   /* the extra rounds asked for */
  if (m->r[0] >= m->next_event - 1e-9) {
    m->r[3] += 1.0;
    m->next_event += 1.0;
    m->i[1] = m->i[0];
    return m->i[1] > 0;
  }
  return 0;
}
