/* Typed inputs and outputs (FMI 3): x' = u k with the Float32 input u (value reference 100, set
   only through fmi3SetFloat32: the Float64 API refuses it) and the discrete Int32 input k, which
   the FMU accepts only in initialisation or event mode (FMI: a discrete input changes at events);
   the Float32 output y = x (value reference 101). With k = floor(t) and u constant:
   x = u (k (k - 1) / 2 + k (t - k)). */
#define NR 4
#define NI 1
#define NB 0
#define NX 1
#define NZ 0
#define HAS_DD 0
#define TOKEN "{cosim-test-typed}"
static const unsigned X_VR[NX] = {1}, DX_VR[NX] = {2};
#define MODEL_SET_INT_OK(m, vr) ((m)->mode == 1 || (m)->mode == 2 || (m)->cs)
#include "frame.h"
#include "marker.h"

#define U_VR 100u
#define Y_VR 101u
static void model_start(Model *m) { m->r[1] = 0.0; m->r[3] = 1.0; m->i[0] = 1; }
static void model_calc(Model *m) { m->r[2] = m->r[3] * m->i[0]; }
static void model_z(Model *m, double *z) { (void)m; (void)z; }
static int model_event(Model *m, int *changed) { (void)m; (void)changed; return 0; }

fmi3Status fmi3SetFloat32(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Float32 v[], size_t nv) {
  Model *m = (Model *)c;
  size_t k;
  (void)nv;
  for (k = 0; k < n; k++) {
    if (vr[k] != U_VR) return fmi3Error;
    m->r[3] = v[k];
  }
  model_calc(m);
  return fmi3OK;
}
fmi3Status fmi3GetFloat32(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Float32 v[], size_t nv) {
  Model *m = (Model *)c;
  size_t k;
  (void)nv;
  for (k = 0; k < n; k++) {
    if (vr[k] == U_VR) v[k] = (fmi3Float32)m->r[3];
    else if (vr[k] == Y_VR) v[k] = (fmi3Float32)m->r[1];
    else return fmi3Error;
  }
  return fmi3OK;
}
