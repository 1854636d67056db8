/* A test block for the external-block interface (cosim/solver/native/cosim_model.h).
 *
 * Unknowns x (state) and z (algebraic), input u; parameters a, b, c, x_max, x_reset and
 * with_jacobian:
 *   rows:      x' + a x - b u = 0,    z - c x = 0
 *   indicator: x - x_max  (when it fires the block resets x := x_reset)
 * With a constant input the closed form between resets is
 *   x(t) = b u / a + (x0 - b u / a) exp(-a t).
 */
#include <stdlib.h>
#include "cosim_model.h"

typedef struct { double a, b, c, x_max, x_reset; } leaky;

/* dependencies: x[0] = x, x[1] = z, x[2] = u */
static int residual(void *self, double t, const double *x, const double *xp, double *res) {
  leaky *L = (leaky *)self;
  (void)t;
  res[0] = xp[0] + L->a * x[0] - L->b * x[2];
  res[1] = x[1] - L->c * x[0];
  return 0;
}

static int jacobian(void *self, double t, const double *x, const double *xp, double cj, double *J) {
  leaky *L = (leaky *)self;
  (void)t; (void)x; (void)xp;
  /* column-major 2 x 3: J[k + 2 d] */
  J[0] = cj + L->a; J[1] = -L->c;     /* d/dx */
  J[2] = 0.0;       J[3] = 1.0;       /* d/dz */
  J[4] = -L->b;     J[5] = 0.0;       /* d/du */
  return 0;
}

static int events(void *self, double t, const double *x, const double *xp, double *g) {
  leaky *L = (leaky *)self;
  (void)t; (void)xp;
  g[0] = x[0] - L->x_max;
  return 0;
}

static int update(void *self, double t, double *x, int *changed) {
  leaky *L = (leaky *)self;
  (void)t;
  x[0] = L->x_reset;
  *changed = 1;
  return 0;
}

static void destroy(void *self) { free(self); }

cosim_block *leaky_integrator_create(const double *p, int n) {
  cosim_block *B;
  leaky *L;
  if (n != 6) return NULL;
  B = (cosim_block *)calloc(1, sizeof(cosim_block));
  L = (leaky *)calloc(1, sizeof(leaky));
  if (!B || !L) { free(B); free(L); return NULL; }
  L->a = p[0]; L->b = p[1]; L->c = p[2]; L->x_max = p[3]; L->x_reset = p[4];
  B->self = L;
  B->n_rows = 2;
  B->n_dep = 3;
  B->n_ev = 1;
  B->residual = residual;
  B->jacobian = p[5] != 0.0 ? jacobian : NULL;
  B->events = events;
  B->event_update = update;
  B->free = destroy;
  return B;
}
