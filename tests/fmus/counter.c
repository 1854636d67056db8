/* A staircase counter without continuous states: time events every `period` seconds
   (nextEventTime) and discrete updates only. Outputs: count (Int32) = floor(t / period), odd
   (Boolean) = count mod 2, and in FMI 3 total (UInt64) = count * 2^40 (beyond Int32, exact in a
   double) and level (Float64 of discrete variability) = 0.5 count. The Int32 parameter stop_at
   (when positive) asks the importer to terminate the simulation when count reaches it. */
#define NR 3
#define NI 2
#define NB 1
#define NX 0
#define NZ 0
#define HAS_DD 0
#define TOKEN "{cosim-test-counter}"
static const unsigned X_VR[1] = {0}, DX_VR[1] = {0};
#define MODEL_TERMINATE(m) ((m)->i[1] > 0 && (m)->i[0] >= (m)->i[1])
#include "frame.h"
#include "marker.h"

#define TOTAL_VR 20u
static void model_start(Model *m) {
  m->r[1] = 1.0;
  m->i[0] = 0;
  m->b[0] = 0;
  m->next_defined = 1;
  m->next_event = m->r[1];
}
static void model_calc(Model *m) { m->r[2] = 0.5 * m->i[0]; m->b[0] = m->i[0] % 2; }
static void model_z(Model *m, double *z) { (void)m; (void)z; }
static int model_event(Model *m, int *changed) {
  (void)changed;
  if (m->next_defined && m->r[0] >= m->next_event - 1e-9) {
    m->i[0] += 1;
    m->next_event += m->r[1];
  }
  return 0;
}

#if FMI_VERSION == 3
fmi3Status fmi3GetUInt64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3UInt64 v[], size_t nv) {
  Model *m = (Model *)c;
  size_t k;
  (void)nv;
  for (k = 0; k < n; k++) {
    if (vr[k] != TOTAL_VR) return fmi3Error;
    v[k] = (fmi3UInt64)m->i[0] << 40;
  }
  return fmi3OK;
}
#endif
