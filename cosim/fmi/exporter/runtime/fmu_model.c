/*
 * fmu_model.c -- the model side of an exported cosim FMU (see fmu_model.h).
 *
 * Model Exchange needs explicit derivatives of a DAE F(t, z, z') = 0 (z scaled by nominals,
 * differential variables id = 1, algebraic id = 0). At (t, differential z) the unknowns
 * w = (z'_differential, z_algebraic) solve F = 0 by Newton's method with the generated analytic
 * Jacobian: dF/dz' = J(cj = 1) - J(cj = 0) for the differential columns, dF/dz = J(cj = 0) for the
 * algebraic ones. Exact directional derivatives follow from the implicit function theorem with the
 * same matrix (its LU: cosim_lu_factor, dense_solver.c). Events: an indicator fires when it crosses
 * zero in its declared direction since the last event (the driver's IDASetRootDirection semantics);
 * what it does is decided by the driver's own interpreter of the event table (events.c: mode
 * transitions, state resets, spurious roots, time events).
 */
#include <math.h>
#include <limits.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmu_model.h"
#include "dense_solver.h"

#define NEWTON_MAX_ITERS 50
#define NEWTON_TOL 1e-12   /* relative, per unknown */
#define NEWTON_ATOL 1e-14  /* absolute, scaled unknowns (z ~ 1; z' ~ 1/s) */
#define NEWTON_STALL_TOL 1e-8
#define NEWTON_STALL_ATOL 1e-10
#define NEWTON_ROUNDOFF 1e-12   /* a rescue's residual at round-off: rows scaled by their nominals */

static size_t at_least1(int k) { return (size_t)(k > 0 ? k : 1); }

void fmu_logf(fmu_inst *m, int status, const char *category, const char *fmt, ...) {
  char buf[1024];
  va_list ap;
  if (!m || !m->log) return;
  if (status == FMU_OK && !m->logging) return;
  va_start(ap, fmt);
  vsnprintf(buf, sizeof(buf), fmt, ap);
  va_end(ap);
  m->log(m, status, category, buf);
}

static const char *PHASES[] = {"Instantiated", "Initialization Mode", "Event Mode", "Continuous-Time Mode",
                               "Step Mode", "Terminated", "an error state"};

int fmu_allowed(fmu_inst *m, const char *f, unsigned mask) {
  if (!m) return 0;
  if (mask & FMU_PHASE_BIT(m->phase)) return 1;
  fmu_logf(m, FMU_ERROR, "logStatusError", "%s may not be called in %s", f, PHASES[m->phase]);
  return 0;
}

int fmu_kind_is(fmu_inst *m, fmu_kind kind, const char *what) {
  if (m->kind == kind) return 1;
  fmu_logf(m, FMU_ERROR, "logStatusError", "%s: not available for %s", what,
           m->kind == FMU_ME ? "Model Exchange" : "Co-Simulation");
  return 0;
}

static void load_starts(fmu_inst *m) {
  memcpy(m->p, fmu_p0, sizeof(double) * at_least1(fmu_n_params));
  memcpy(m->z, fmu_z0, sizeof(double) * at_least1(fmu_n));
  memset(m->zp, 0, sizeof(double) * at_least1(fmu_n));
  memcpy(m->mode, fmu_mode0, sizeof(int) * at_least1(fmu_n_modes));
  m->solved = 0;
  m->have_good = 0;
  m->newton_rescues = 0;
  m->inputs_changed = 0;
  m->state_taken = 0;
  m->n_events = 0;
  m->te_next = 0;
  m->last_event = 0.0;   /* the start time until the first event (set again by fmu_enter_init) */
  m->t = m->t_start = 0.0;
  m->stop_defined = 0;
  m->t_stop = 0.0;
}

/* each event that acted, as the FMU counts and logs it */
static void event_logged(void *owner, int ev, int dir, double t, int changed) {
  fmu_inst *m = (fmu_inst *)owner;
  (void)dir;
  if (ev < fmu_n_events) m->hit[ev] = 1;
  m->n_events++;
  m->last_event = t;
  if (ev < fmu_n_events)
    fmu_logf(m, FMU_OK, "logEvents", "event %d at t=%.17g%s", ev, t, changed ? " (mode or state changed)" : "");
  else
    fmu_logf(m, FMU_OK, "logEvents", "time event %d at t=%.17g", ev - fmu_n_events, t);
}

/* the simulator's event table and its interpreter (no external blocks, no chatter guard: an
   importer steps through the events) */
static int events_init(fmu_inst *m) {
  cosim_event_table *T = &m->evt;
  T->n_root = fmu_n_events;
  T->ev_action = fmu_ev_action;
  T->n_time = fmu_n_time_events;
  T->te_time = fmu_te_time;
  T->te_action = fmu_te_action;
  T->act_slot = fmu_act_slot;
  T->act_trans_start = fmu_act_trans_start;
  T->act_trans_count = fmu_act_trans_count;
  T->trans_from = fmu_trans_from;
  T->trans_to = fmu_trans_to;
  T->act_reset = fmu_act_reset;
  T->act_block = fmu_act_block;
  T->act_chatter = fmu_act_chatter;
  m->ev.table = T;
  m->ev.ctx = &m->ctx;
  m->ev.mode = m->mode;
  m->ev.max_events = LONG_MAX;
  m->ev.logged = event_logged;
  m->ev.owner = m;
  m->ev.message = m->ev_message;
  m->ev.message_size = sizeof(m->ev_message);
  return cosim_events_init(&m->ev, 0, 0, 0, 0.0);
}

fmu_inst *fmu_new(fmu_kind kind, const char *name) {
  fmu_inst *m = (fmu_inst *)calloc(1, sizeof(fmu_inst));
  size_t n = at_least1(fmu_n), no = at_least1(fmu_n_outputs), ni = at_least1(fmu_n_inputs);
  size_t ne = at_least1(fmu_n_events);
  int k;
  if (!m) return NULL;
  m->kind = kind;
  snprintf(m->name, sizeof(m->name), "%s", name ? name : "");
#define ALLOC(ptr, type, count) if (!((ptr) = (type *)calloc((count), sizeof(type)))) { fmu_free(m); return NULL; }
  ALLOC(m->p, double, at_least1(fmu_n_params));
  ALLOC(m->z, double, n);
  ALLOC(m->zp, double, n);
  ALLOC(m->g_ref, double, ne);
  ALLOC(m->g_max, double, ne);
  ALLOC(m->hit, int, ne);
  ALLOC(m->found, int, ne);
  ALLOC(m->g, double, ne);
  ALLOC(m->out, double, no);
  ALLOC(m->res, double, n);
  ALLOC(m->jv, double, at_least1(fmu_nnz));
  ALLOC(m->J0, double, n * n);
  ALLOC(m->M, double, n * n);
  ALLOC(m->rhs, double, n);
  ALLOC(m->w_old, double, n);
  ALLOC(m->z_good, double, n);
  ALLOC(m->zp_good, double, n);
  ALLOC(m->z_aim, double, n);
  ALLOC(m->z_back, double, n);
  ALLOC(m->zp_back, double, n);
  ALLOC(m->seed_z, double, n);
  ALLOC(m->dz, double, n);
  ALLOC(m->dzp, double, n);
  ALLOC(m->dres_du, double, n * ni);
  ALLOC(m->dy, double, no * n);
  ALLOC(m->dyp, double, no * n);
  ALLOC(m->du, double, no * ni);
  ALLOC(m->u_seed, double, ni);
  ALLOC(m->mode, int, at_least1(fmu_n_modes));
  ALLOC(m->piv, int, n);
  ALLOC(m->want, int, no);
  ALLOC(m->cs_atol, double, n);
#undef ALLOC
  for (k = 0; k < fmu_n_outputs; k++) m->want[k] = 1;
  m->ctx.p = m->p;
  m->ctx.mode = m->mode;
  m->ctx.nominal = fmu_nominal;
  m->ctx.row_nominal = fmu_row_nominal;
  m->ctx.elements = NULL;
  m->ctx.n_kinds = 0;
  m->ctx.n = fmu_n;
  if (events_init(m) != 0) { fmu_free(m); return NULL; }
  load_starts(m);
  m->phase = PH_INSTANTIATED;
  return m;
}

void fmu_free(fmu_inst *m) {
  if (!m) return;
  fmu_cs_free(m);
  free(m->p); free(m->z); free(m->zp); free(m->g_ref); free(m->g_max); free(m->hit); free(m->g); free(m->out); free(m->res);
  free(m->jv); free(m->J0); free(m->M); free(m->rhs); free(m->w_old); free(m->seed_z);
  free(m->z_good); free(m->zp_good); free(m->z_aim); free(m->z_back); free(m->zp_back); free(m->dz); free(m->dzp);
  free(m->dres_du); free(m->dy); free(m->dyp); free(m->du); free(m->u_seed); free(m->mode);
  free(m->piv); free(m->want); free(m->cs_atol); free(m->found);
  cosim_events_free(&m->ev);
  free(m);
}

void fmu_reset(fmu_inst *m) {
  fmu_cs_free(m);
  load_starts(m);
  m->phase = PH_INSTANTIATED;
}

/* dense column-major J(cj) from the generated CSC values */
static void dense_jacobian(fmu_inst *m, double cj, double *J) {
  int n = fmu_n, j, q;
  memset(m->jv, 0, sizeof(double) * at_least1(fmu_nnz));
  cosim_jacobian(&m->ctx, m->t, m->z, m->zp, cj, m->jv);
  memset(J, 0, sizeof(double) * (size_t)n * (size_t)n);
  for (j = 0; j < n; j++)
    for (q = fmu_colptr[j]; q < fmu_colptr[j + 1]; q++) J[fmu_rowidx[q] + (size_t)n * j] = m->jv[q];
}

/* Newton matrix at the current point: dF/dz' (differential columns), dF/dz (algebraic), LU-factored;
   J0 keeps dF/dz */
static int newton_matrix(fmu_inst *m) {
  int n = fmu_n, i, j;
  dense_jacobian(m, 0.0, m->J0);
  dense_jacobian(m, 1.0, m->M);
  for (j = 0; j < n; j++)
    for (i = 0; i < n; i++) {
      size_t q = i + (size_t)n * j;
      m->M[q] = fmu_id[j] != 0.0 ? m->M[q] - m->J0[q] : m->J0[q];
    }
  return cosim_lu_factor(m->M, n, m->piv);
}

/* the unknown i of the Newton iteration: z' of a differential variable, z of an algebraic one */
static double *unknown(fmu_inst *m, int i) { return fmu_id[i] != 0.0 ? &m->zp[i] : &m->z[i]; }

static double residual_norm(const double *res, int n) {
  double worst = 0.0;
  int i;
  for (i = 0; i < n; i++)
    if (!(fabs(res[i]) <= worst)) worst = fabs(res[i]);   /* NaN propagates */
  return worst;
}

enum { NEWTON_OK = 0, NEWTON_NOT_FINITE = 1, NEWTON_SINGULAR = 2, NEWTON_NO_CONVERGENCE = 3 };
enum { NEWTON_PLAIN = 0, NEWTON_DAMPED = 1, NEWTON_FULL = 2 };

/* One Newton solve of F = 0 for the unknowns w from their current values. NEWTON_PLAIN: a step that
   does not lower the residual (a friction law saturating where a foot breaks away: a full step
   overshoots onto the flat tail of its sigmoid) or makes it non-finite is halved, up to 8 times, and
   the matrix refreshed at the next iteration; in between the matrix is kept for up to 4 iterations
   (chord steps). The rescues (below) refresh the matrix at every iteration; NEWTON_DAMPED halves a
   step up to 30 times while the residual does not decrease, NEWTON_FULL only while it is not finite
   (the max-norm of rows of unlike scales can forbid the steps that converge: a foot's bending rate
   crossing its friction valley). Returns a NEWTON_* code; *last: the last step over the tolerance. */
/* w += the Newton step in rhs (w_old: before); worst, loose: max_i |step_i| / (rtol |w_i| + atol) for
   the tolerance and the looser stall bound, per unknown (scaled); NaN propagates */
static void take_step(fmu_inst *m, double *worst, double *loose) {
  int i;
  *worst = *loose = 0.0;
  for (i = 0; i < fmu_n; i++) {
    double *w = unknown(m, i);
    double r;
    m->w_old[i] = *w;
    *w += m->rhs[i];
    r = fabs(m->rhs[i]) / (NEWTON_TOL * fabs(*w) + NEWTON_ATOL);
    if (!(r <= *worst)) *worst = r;
    r = fabs(m->rhs[i]) / (NEWTON_STALL_TOL * fabs(*w) + NEWTON_STALL_ATOL);
    if (!(r <= *loose)) *loose = r;
  }
}

static int newton(fmu_inst *m, int how, double *last) {
  int n = fmu_n, i, it, refresh = 1, max_halvings = how == NEWTON_PLAIN ? 8 : 30;
  *last = INFINITY;
  cosim_residual(&m->ctx, m->t, m->z, m->zp, m->res);
  for (it = 0; it < NEWTON_MAX_ITERS; it++) {
    double worst, loose, norm0, lambda;
    int stalled, ls;
    for (i = 0; i < n; i++)
      if (!isfinite(m->res[i])) { m->newton_row = i; return NEWTON_NOT_FINITE; }
    norm0 = residual_norm(m->res, n);
    if ((refresh || how != NEWTON_PLAIN || it % 4 == 0) && newton_matrix(m) != 0) return NEWTON_SINGULAR;
    refresh = 0;
    for (i = 0; i < n; i++) m->rhs[i] = -m->res[i];
    cosim_lu_solve(m->M, n, m->piv, m->rhs);
    take_step(m, &worst, &loose);
    if (!isfinite(worst)) return NEWTON_SINGULAR;
    /* converged, or stalled at round-off: the step no longer shrinks and is within the looser bound
       (rows that subtract large terms, e.g. absolute pressures, carry round-off of ~1e-15 of them) */
    stalled = it > 0 && worst > 0.25 * *last && loose <= 1.0;
    /* a rescue also stops where the residual itself is at round-off and the step no longer shrinks:
       near a breakaway the matrix's condition reaches 1e8 and more, and the steps then circle
       within 1e-7 of the solution (a foot's bending rate at fmpy's rtol 1e-8, t = 0.139 s) */
    if (how != NEWTON_PLAIN && it > 0 && worst > 0.25 * *last && norm0 <= NEWTON_ROUNDOFF) stalled = 1;
    if (worst <= 1.0 || stalled) return NEWTON_OK;
    *last = worst;
    /* the full step's residual; halve the step while it does not decrease (a NaN never does) */
    cosim_residual(&m->ctx, m->t, m->z, m->zp, m->res);
    for (ls = 0, lambda = 1.0; ls < max_halvings && !(residual_norm(m->res, n) < (how == NEWTON_FULL ? INFINITY : norm0));
         ls++) {
      lambda *= 0.5;
      for (i = 0; i < n; i++) *unknown(m, i) = m->w_old[i] + lambda * m->rhs[i];
      cosim_residual(&m->ctx, m->t, m->z, m->zp, m->res);
    }
    if (ls > 0) refresh = 1;
  }
  return NEWTON_NO_CONVERGENCE;
}

/* the unknowns from zsrc (algebraic z) and zpsrc (differential z', NULL: 0) at the target's states */
static void load_unknowns(fmu_inst *m, const double *zsrc, const double *zpsrc) {
  int i;
  for (i = 0; i < fmu_n; i++) {
    m->z[i] = fmu_id[i] != 0.0 ? m->z_aim[i] : zsrc[i];
    m->zp[i] = fmu_id[i] != 0.0 && zpsrc ? zpsrc[i] : 0.0;
  }
}

/* damped, then full Newton from a guess */
static int from_guess(fmu_inst *m, const double *zsrc, const double *zpsrc, double *last) {
  int rc;
  load_unknowns(m, zsrc, zpsrc);
  rc = newton(m, NEWTON_DAMPED, last);
  if (rc == NEWTON_OK) return rc;
  load_unknowns(m, zsrc, zpsrc);
  return newton(m, NEWTON_FULL, last);
}

/* Natural-parameter continuation from the last converged point (t_good, z_good) to the target
   (t_aim, z_aim's states): the states and time move along the segment between them in sub-steps,
   each solved by full Newton from the previous one's unknowns; a failed sub-step is halved (down to
   1/4096 of the way), a converged one lets the next double (up to half the way). */
static int continuation(fmu_inst *m, double t_aim, double *last) {
  int n = fmu_n, i, rc = NEWTON_NO_CONVERGENCE;
  double s = 0.0, ds = 0.25;
  memcpy(m->z, m->z_good, sizeof(double) * (size_t)n);
  memcpy(m->zp, m->zp_good, sizeof(double) * (size_t)n);
  while (s < 1.0 && ds >= 1.0 / 4096.0) {
    double s1 = s + ds >= 1.0 ? 1.0 : s + ds;
    memcpy(m->z_back, m->z, sizeof(double) * (size_t)n);
    memcpy(m->zp_back, m->zp, sizeof(double) * (size_t)n);
    for (i = 0; i < n; i++)
      if (fmu_id[i] != 0.0) m->z[i] = s1 == 1.0 ? m->z_aim[i] : m->z_good[i] + s1 * (m->z_aim[i] - m->z_good[i]);
    m->t = s1 == 1.0 ? t_aim : m->t_good + s1 * (t_aim - m->t_good);
    rc = newton(m, NEWTON_FULL, last);
    if (rc == NEWTON_OK) {
      s = s1;
      if (ds < 0.5) ds *= 2.0;
    } else {
      memcpy(m->z, m->z_back, sizeof(double) * (size_t)n);
      memcpy(m->zp, m->zp_back, sizeof(double) * (size_t)n);
      ds *= 0.5;
    }
  }
  m->t = t_aim;
  return s == 1.0 ? NEWTON_OK : rc;
}

/* When Newton from the current unknowns fails (a poor guess after a large change of the states, an
   iterate on a flat law's tail where the matrix is singular, or a non-finite residual there): damped,
   then full Newton from the last converged unknowns, the continuation from the last converged point,
   then damped and full Newton from the start guesses. On failure the unknowns are left at the last converged ones
   (the next call starts from there, not from the failed iterate). */
static int rescue(fmu_inst *m, int rc, double *last) {
  double t_aim = m->t;
  m->newton_rescues++;
  if (m->have_good) {
    rc = from_guess(m, m->z_good, m->zp_good, last);
    if (rc != NEWTON_OK) rc = continuation(m, t_aim, last);
  }
  if (rc != NEWTON_OK) rc = from_guess(m, fmu_z0, NULL, last);
  if (rc != NEWTON_OK && m->have_good) load_unknowns(m, m->z_good, m->zp_good);
  if (rc == NEWTON_OK)
    fmu_logf(m, FMU_OK, "logNewton", "t=%.17g: Newton from the current unknowns failed, rescued (%ld so far)",
             m->t, m->newton_rescues);
  return rc;
}

static void newton_failed(fmu_inst *m, int rc, double last) {
  if (rc == NEWTON_NOT_FINITE)
    fmu_logf(m, FMU_ERROR, "logStatusError", "residual row %d is not finite at t=%.17g", m->newton_row, m->t);
  else if (rc == NEWTON_SINGULAR)
    fmu_logf(m, FMU_ERROR, "logStatusError",
             "singular Newton matrix at t=%.17g (the DAE is not index 1 at this point)", m->t);
  else
    fmu_logf(m, FMU_ERROR, "logStatusError",
             "Newton iteration for the derivatives and algebraic variables did not converge at t=%.17g (step %g "
             "times the tolerance)", m->t, last);
}

/* z' of the differential and z of the algebraic variables from F = 0 at (t, states, inputs, modes):
   Newton from the current unknowns, rescued when it fails (globalised: damped restarts and a
   continuation from the last converged point). */
static int solve(fmu_inst *m) {
  int n = fmu_n, i, rc;
  double last;
  if (m->solved) return 0;
  for (i = 0; i < n; i++)
    if (fmu_id[i] == 0.0) m->zp[i] = 0.0;
  memcpy(m->z_aim, m->z, sizeof(double) * at_least1(n));
  rc = newton(m, NEWTON_PLAIN, &last);
  if (rc != NEWTON_OK) rc = rescue(m, rc, &last);
  if (rc != NEWTON_OK) {
    newton_failed(m, rc, last);
    return -1;
  }
  memcpy(m->z_good, m->z, sizeof(double) * at_least1(n));
  memcpy(m->zp_good, m->zp, sizeof(double) * at_least1(n));
  m->t_good = m->t;
  m->have_good = 1;
  m->solved = 1;
  return 0;
}

static int outputs(fmu_inst *m) {
  if (solve(m) != 0) return -1;
  if (fmu_n_outputs > 0) cosim_outputs(&m->ctx, m->t, m->z, m->zp, m->want, m->out);
  return 0;
}

static int indicators(fmu_inst *m) {
  if (solve(m) != 0) return -1;
  if (fmu_n_events > 0) cosim_events(&m->ctx, m->t, m->z, m->zp, m->g);
  return 0;
}

/* ---------------- value access ---------------- */
static int check_vr(fmu_inst *m, unsigned vr) {
  if ((int)vr >= fmu_n_vr || vr >= 0x7fffffffu) {
    fmu_logf(m, FMU_ERROR, "logStatusError", "unknown value reference %u", vr);
    return -1;
  }
  return 0;
}

static const char *const TYPE_NAME[] = {"a Float64", "a Boolean", "an integer"};

/* every value reference known and of the type its getter reads */
static int check_types(fmu_inst *m, int type, const char *getter, const unsigned *vr, size_t nvr) {
  size_t k;
  for (k = 0; k < nvr; k++) {
    if (check_vr(m, vr[k]) != 0) return -1;
    if (fmu_vr_type[vr[k]] != type) {
      fmu_logf(m, FMU_ERROR, "logStatusError", "%s: value reference %u is %s variable, not %s one", getter,
               vr[k], TYPE_NAME[fmu_vr_type[vr[k]]], TYPE_NAME[type]);
      return -1;
    }
  }
  return 0;
}

/* the values, as doubles, of known value references of any type */
static int get_values(fmu_inst *m, const unsigned *vr, size_t nvr, double *value) {
  size_t k;
  int need_out = 0, need_g = 0;
  for (k = 0; k < nvr; k++) {
    if (fmu_vr_kind[vr[k]] == VR_OUTPUT) need_out = 1;
    if (fmu_vr_kind[vr[k]] == VR_INDICATOR) need_g = 1;
    if (fmu_vr_kind[vr[k]] == VR_DER || fmu_vr_kind[vr[k]] == VR_ALG) if (solve(m) != 0) return FMU_ERROR;
  }
  if (need_out && outputs(m) != 0) return FMU_ERROR;
  if (need_g && indicators(m) != 0) return FMU_ERROR;
  for (k = 0; k < nvr; k++) {
    int i = fmu_vr_index[vr[k]];
    switch (fmu_vr_kind[vr[k]]) {
    case VR_TIME: value[k] = m->t; break;
    case VR_STATE: case VR_ALG: value[k] = fmu_nominal[i] * m->z[i]; break;
    case VR_DER: value[k] = fmu_nominal[i] * m->zp[i]; break;
    case VR_OUTPUT: value[k] = m->out[i]; break;
    case VR_PARAM: case VR_CALC_PARAM: value[k] = m->p[i]; break;
    case VR_INPUT: value[k] = m->p[fmu_input_slot[i]]; break;
    case VR_INDICATOR: value[k] = m->g[i]; break;
    case VR_EVENT_COUNT: value[k] = (double)m->n_events; break;
    case VR_LAST_EVENT: value[k] = m->last_event; break;
    default: return FMU_ERROR;
    }
  }
  return FMU_OK;
}

int fmu_get_real(fmu_inst *m, const unsigned *vr, size_t nvr, double *value) {
  if (check_types(m, VT_FLOAT, "Float64 getter", vr, nvr) != 0) return FMU_ERROR;
  return get_values(m, vr, nvr, value);
}

int fmu_get_discrete(fmu_inst *m, int type, const char *getter, const unsigned *vr, size_t nvr, long long *value) {
  double buf[64];   /* read in chunks: no allocation on the getter's path */
  size_t k0, k;
  if (check_types(m, type, getter, vr, nvr) != 0) return FMU_ERROR;
  for (k0 = 0; k0 < nvr; k0 += 64) {
    size_t n = nvr - k0 < 64 ? nvr - k0 : 64;
    if (get_values(m, vr + k0, n, buf) != FMU_OK) return FMU_ERROR;
    for (k = 0; k < n; k++) {
      if (!isfinite(buf[k])) {
        fmu_logf(m, FMU_ERROR, "logStatusError", "%s: value reference %u is not finite (%g)", getter, vr[k0 + k],
                 buf[k]);
        return FMU_ERROR;
      }
      /* an integer output is integral by construction (a mode's value); the Boolean is its being nonzero */
      if (type == VT_BOOLEAN) value[k0 + k] = buf[k] != 0.0;
      else value[k0 + k] = (long long)llround(buf[k]);
    }
  }
  return FMU_OK;
}

int fmu_set_real(fmu_inst *m, const unsigned *vr, size_t nvr, const double *value) {
  size_t k;
  int early = m->phase == PH_INSTANTIATED || m->phase == PH_INIT;
  for (k = 0; k < nvr; k++) {
    int kind, i;
    if (check_vr(m, vr[k]) != 0) return FMU_ERROR;
    kind = fmu_vr_kind[vr[k]];
    i = fmu_vr_index[vr[k]];
    if (isnan(value[k]) || (!isfinite(value[k]) && kind != VR_PARAM)) {
      fmu_logf(m, FMU_ERROR, "logStatusError", "value reference %u: %g is not a finite number", vr[k], value[k]);
      return FMU_ERROR;
    }
    if (kind == VR_INPUT) {
      double *slot = &m->p[fmu_input_slot[i]];
      if (*slot != value[k]) { *slot = value[k]; m->solved = 0; m->inputs_changed = 1; }
    } else if ((kind == VR_PARAM || kind == VR_STATE) && early) {
      if (kind == VR_PARAM) m->p[i] = value[k];
      else m->z[i] = value[k] / fmu_nominal[i];
      m->solved = 0;
    } else if (kind == VR_PARAM || kind == VR_STATE) {
      fmu_logf(m, FMU_ERROR, "logStatusError",
               "value reference %u is a %s: it can be set only before initialization ends", vr[k],
               kind == VR_PARAM ? "fixed parameter" : "state's start value");
      return FMU_ERROR;
    } else {
      fmu_logf(m, FMU_ERROR, "logStatusError", "value reference %u cannot be set (it is calculated)", vr[k]);
      return FMU_ERROR;
    }
  }
  if (early) fmu_derived(m->p);
  return FMU_OK;
}

/* ---------------- life cycle ---------------- */
int fmu_enter_init(fmu_inst *m, double t_start, int stop_defined, double t_stop) {
  if (!isfinite(t_start) || (stop_defined && !(t_stop >= t_start))) {
    fmu_logf(m, FMU_ERROR, "logStatusError", "start time %g / stop time %g: expected finite, start <= stop",
             t_start, t_stop);
    return FMU_ERROR;
  }
  m->t = m->t_start = t_start;
  m->last_event = t_start;   /* defined before the first event: never NaN */
  m->stop_defined = stop_defined;
  m->t_stop = t_stop;
  m->solved = 0;
  m->phase = PH_INIT;
  return FMU_OK;
}

/* The side of zero each indicator is taken to be on (g_ref: -1, 0, +1), from its sign. An importer
   locates a crossing to within its own tolerance, so at the event the indicator may still be a hair
   before zero: a value within eps = 1e-10 of the largest magnitude the indicator has shown counts as
   crossed, and a crossed indicator is put on its far side (unless its expression changed with the mode). */
static double eps_of(const fmu_inst *m, int e) { return 1e-10 * m->g_max[e]; }

static double sign_of(double g, double keep) { return g > 0.0 ? 1.0 : g < 0.0 ? -1.0 : keep; }

static void track_magnitudes(fmu_inst *m, int first) {
  int e;
  for (e = 0; e < fmu_n_events; e++) {
    double a = fabs(m->g[e]);
    if (first) m->g_max[e] = 0.0;
    if (isfinite(a) && a > m->g_max[e]) m->g_max[e] = a;
    if (first) m->g_ref[e] = sign_of(m->g[e], 0.0);
  }
}

static int fired(const fmu_inst *m, int e) {
  double before = m->g_ref[e], now = m->g[e], eps = eps_of(m, e);
  int dir = fmu_ev_direction[e];
  if (dir > 0) return before < 0.0 && now >= -eps;
  if (dir < 0) return before > 0.0 && now <= eps;
  return (before < 0.0 && now >= -eps) || (before > 0.0 && now <= eps);
}

/* like the driver, a time event at (or past) the stop time is not applied */
static int at_stop(const fmu_inst *m, int k) { return m->stop_defined && fmu_te_time[k] >= m->t_stop; }

static cosim_event_point here(fmu_inst *m) {
  cosim_event_point at;
  at.t = m->t;
  at.y = m->z;
  at.yp = m->zp;
  return at;
}

/* the time events due at the current time (all up to it), as the driver applies them: each a restart;
   returns 1 if any was applied. logged 0: at the start, acting on the initial state (as cosim_start). */
static int time_events_due(fmu_inst *m, int logged) {
  double t = m->t, slack = 1e-12 * (fabs(t) > 1.0 ? fabs(t) : 1.0);
  cosim_event_point at = here(m);
  int stop = 0, any;
  any = cosim_time_events_handle(&m->ev, &m->te_next, t + slack, m->stop_defined ? m->t_stop : INFINITY, &at,
                                 logged, &stop);
  if (any) m->solved = 0;
  return any;
}

int fmu_exit_init(fmu_inst *m) {
  fmu_derived(m->p);
  m->solved = 0;
  if (m->kind == FMU_CS && fmu_n > 0) {
    /* IDA starts from the start values and guesses, z' = 0, exactly as the simulator does */
    memcpy(m->dz, m->z, sizeof(double) * (size_t)fmu_n);   /* dz: scratch, solve() uses rhs */
    if (indicators(m) != 0) return FMU_ERROR;
    track_magnitudes(m, 1);
    memcpy(m->z, m->dz, sizeof(double) * (size_t)fmu_n);
    memset(m->zp, 0, sizeof(double) * (size_t)fmu_n);
    if (fmu_cs_start(m) != 0) return FMU_ERROR;
  } else {
    time_events_due(m, 0);   /* those at or before the start act on the initial state (cosim_start) */
    if (indicators(m) != 0) return FMU_ERROR;
    track_magnitudes(m, 1);
  }
  m->inputs_changed = 0;
  m->phase = m->kind == FMU_ME ? PH_EVENT : PH_STEP;
  return FMU_OK;
}


int fmu_update_discrete(fmu_inst *m, int *values_changed, int *next_defined, double *next_time) {
  int e, changed, stop = 0;
  cosim_event_point at;
  *values_changed = 0;
  *next_defined = 0;
  *next_time = 0.0;
  if (indicators(m) != 0) return FMU_ERROR;
  for (e = 0; e < fmu_n_events; e++) {
    m->hit[e] = 0;
    m->found[e] = fired(m, e);
  }
  at = here(m);
  changed = cosim_roots_handle(&m->ev, m->found, &at, &stop);
  if (time_events_due(m, 1)) changed = 1;   /* a scheduled time is a restart (the driver's rule) */
  if (changed) {
    m->solved = 0;
    if (indicators(m) != 0) return FMU_ERROR;
  }
  if (m->te_next < fmu_n_time_events && !at_stop(m, m->te_next)) {
    *next_defined = 1;
    *next_time = fmu_te_time[m->te_next];
  }
  for (e = 0; e < fmu_n_events; e++) {
    int dir = fmu_ev_direction[e];
    if (m->hit[e] && !changed)
      m->g_ref[e] = dir > 0 ? 1.0 : dir < 0 ? -1.0 : -m->g_ref[e];
    else
      m->g_ref[e] = sign_of(m->g[e], m->g_ref[e]);
  }
  track_magnitudes(m, 0);
  /* a mode switch changes the dynamics: importers must restart their integrator (docs/fmi.md 2.5.6) */
  *values_changed = changed;
  return FMU_OK;
}

int fmu_set_time(fmu_inst *m, double t) {
  if (!isfinite(t)) {
    fmu_logf(m, FMU_ERROR, "logStatusError", "time %g is not finite", t);
    return FMU_ERROR;
  }
  if (t != m->t) { m->t = t; m->solved = 0; }
  return FMU_OK;
}

static int check_nx(fmu_inst *m, size_t nx, size_t expected, const char *what) {
  if (nx != expected) {
    fmu_logf(m, FMU_ERROR, "logStatusError", "%s: %zu values, expected %zu", what, nx, expected);
    return -1;
  }
  return 0;
}

int fmu_set_states(fmu_inst *m, const double *x, size_t nx) {
  int k;
  if (check_nx(m, nx, (size_t)fmu_n_states, "continuous states") != 0) return FMU_ERROR;
  for (k = 0; k < fmu_n_states; k++) {
    int i = fmu_state_index[k];
    double zi;
    if (!isfinite(x[k])) {
      fmu_logf(m, FMU_ERROR, "logStatusError", "continuous state %d is not finite", k);
      return FMU_ERROR;
    }
    zi = x[k] / fmu_nominal[i];
    if (zi != m->z[i]) { m->z[i] = zi; m->solved = 0; }
  }
  return FMU_OK;
}

int fmu_get_states(fmu_inst *m, double *x, size_t nx) {
  int k;
  if (check_nx(m, nx, (size_t)fmu_n_states, "continuous states") != 0) return FMU_ERROR;
  for (k = 0; k < fmu_n_states; k++) x[k] = fmu_nominal[fmu_state_index[k]] * m->z[fmu_state_index[k]];
  return FMU_OK;
}

int fmu_get_derivatives(fmu_inst *m, double *dx, size_t nx) {
  int k;
  if (check_nx(m, nx, (size_t)fmu_n_states, "state derivatives") != 0) return FMU_ERROR;
  if (solve(m) != 0) return FMU_ERROR;
  for (k = 0; k < fmu_n_states; k++) dx[k] = fmu_nominal[fmu_state_index[k]] * m->zp[fmu_state_index[k]];
  return FMU_OK;
}

int fmu_get_nominals(fmu_inst *m, double *nom, size_t nx) {
  int k;
  if (check_nx(m, nx, (size_t)fmu_n_states, "nominals") != 0) return FMU_ERROR;
  for (k = 0; k < fmu_n_states; k++) nom[k] = fmu_nominal[fmu_state_index[k]];
  return FMU_OK;
}

int fmu_get_indicators(fmu_inst *m, double *g, size_t ng) {
  if (check_nx(m, ng, (size_t)fmu_n_events, "event indicators") != 0) return FMU_ERROR;
  if (indicators(m) != 0) return FMU_ERROR;
  if (ng) memcpy(g, m->g, sizeof(double) * ng);
  return FMU_OK;
}

/* the knowns of a directional derivative must be states or inputs, the unknowns derivatives, outputs,
   algebraic (local) variables or states */
static int check_directional(fmu_inst *m, const unsigned *unknown, size_t nu, const unsigned *known, size_t nk) {
  size_t k;
  for (k = 0; k < nk; k++) {
    if (check_vr(m, known[k]) != 0) return -1;
    if (fmu_vr_kind[known[k]] != VR_STATE && fmu_vr_kind[known[k]] != VR_INPUT) {
      fmu_logf(m, FMU_ERROR, "logStatusError", "known %u is neither a continuous state nor an input", known[k]);
      return -1;
    }
  }
  for (k = 0; k < nu; k++) {
    int kind;
    if (check_vr(m, unknown[k]) != 0) return -1;
    kind = fmu_vr_kind[unknown[k]];
    if (kind != VR_DER && kind != VR_OUTPUT && kind != VR_ALG && kind != VR_STATE) {
      fmu_logf(m, FMU_ERROR, "logStatusError", "unknown %u is not a derivative, output or local variable",
               unknown[k]);
      return -1;
    }
  }
  return 0;
}

/* the seeds: scaled states into seed_z, inputs into u_seed */
static void directional_seeds(fmu_inst *m, const unsigned *known, size_t nk, const double *seed) {
  size_t k;
  memset(m->seed_z, 0, sizeof(double) * at_least1(fmu_n));
  memset(m->u_seed, 0, sizeof(double) * at_least1(fmu_n_inputs));
  for (k = 0; k < nk; k++) {
    int idx = fmu_vr_index[known[k]];
    if (fmu_vr_kind[known[k]] == VR_STATE) m->seed_z[idx] += seed[k] / fmu_nominal[idx];
    else m->u_seed[idx] += seed[k];
  }
}

/* the implicit function theorem: M dw = -(dF/dz seed_z + dF/du u_seed); dz, dzp the variables' changes */
static void directional_unknowns(fmu_inst *m) {
  int n = fmu_n, ni = fmu_n_inputs, i, j, q;
  if (ni > 0) fmu_dres_du(&m->ctx, m->t, m->z, m->zp, m->dres_du);
  for (i = 0; i < n; i++) {
    double r = 0.0;
    for (j = 0; j < n; j++)
      if (fmu_id[j] != 0.0) r += m->J0[i + (size_t)n * j] * m->seed_z[j];
    for (q = 0; q < ni; q++) r += m->dres_du[i + (size_t)n * q] * m->u_seed[q];
    m->rhs[i] = -r;
  }
  if (n > 0) cosim_lu_solve(m->M, n, m->piv, m->rhs);
  for (j = 0; j < n; j++) {
    m->dz[j] = fmu_id[j] != 0.0 ? m->seed_z[j] : m->rhs[j];
    m->dzp[j] = fmu_id[j] != 0.0 ? m->rhs[j] : 0.0;
  }
}

/* the change of output idx: through the variables and the inputs */
static double output_sensitivity(const fmu_inst *m, int idx) {
  int n = fmu_n, no = fmu_n_outputs, ni = fmu_n_inputs, j, q;
  double s = 0.0;
  for (j = 0; j < n; j++) s += m->dy[idx + (size_t)no * j] * m->dz[j] + m->dyp[idx + (size_t)no * j] * m->dzp[j];
  for (q = 0; q < ni; q++) s += m->du[idx + (size_t)no * q] * m->u_seed[q];
  return s;
}

/* exact directional derivatives: knowns are states and inputs; unknowns derivatives, outputs,
   algebraic (local) variables and states */
int fmu_directional(fmu_inst *m, const unsigned *unknown, size_t nu, const unsigned *known, size_t nk,
                    const double *seed, double *sens) {
  size_t k;
  if (check_directional(m, unknown, nu, known, nk) != 0) return FMU_ERROR;
  if (solve(m) != 0) return FMU_ERROR;
  if (fmu_n > 0 && newton_matrix(m) != 0) {
    fmu_logf(m, FMU_ERROR, "logStatusError", "singular Newton matrix at t=%.17g", m->t);
    return FMU_ERROR;
  }
  directional_seeds(m, known, nk, seed);
  directional_unknowns(m);
  if (fmu_n_outputs > 0) fmu_dout(&m->ctx, m->t, m->z, m->zp, m->dy, m->dyp, m->du);
  for (k = 0; k < nu; k++) {
    int idx = fmu_vr_index[unknown[k]];
    switch (fmu_vr_kind[unknown[k]]) {
    case VR_DER: sens[k] = fmu_nominal[idx] * m->dzp[idx]; break;
    case VR_ALG: case VR_STATE: sens[k] = fmu_nominal[idx] * m->dz[idx]; break;
    default: sens[k] = output_sensitivity(m, idx);
    }
  }
  return FMU_OK;
}

/* ---------------- Co-Simulation step ---------------- */
int fmu_do_step(fmu_inst *m, double t, double h) {
  int changed, next_defined;
  double next_time;
  if (!(h >= 0.0) || !isfinite(h) || !isfinite(t)) {
    fmu_logf(m, FMU_ERROR, "logStatusError", "doStep: step size %g at %g is not a finite non-negative number", h, t);
    return FMU_ERROR;
  }
  if (fabs(t - m->t) > 1e-9 * (1.0 + fabs(t))) {
    fmu_logf(m, FMU_ERROR, "logStatusError", "doStep: communication point %.17g, the FMU is at %.17g", t, m->t);
    return FMU_ERROR;
  }
  if (m->stop_defined && t + h > m->t_stop * (1.0 + 1e-12) + 1e-12) {
    fmu_logf(m, FMU_ERROR, "logStatusError", "doStep: %.17g + %.17g is past the stop time %.17g", t, h, m->t_stop);
    return FMU_ERROR;
  }
  if (fmu_n > 0) {
    if (fmu_cs_step(m, t, h) != 0) return FMU_ERROR;   /* from the importer's communication point */
    return FMU_OK;
  }
  /* no continuous states: the inputs are held over the step, the indicators are checked (and the
     time events applied) at its end */
  m->t = t + h;
  m->solved = 0;
  return fmu_update_discrete(m, &changed, &next_defined, &next_time);
}

/* ---------------- FMU state ---------------- */
struct fmu_state {
  int phase, solved, te_next;
  double t;
  long n_events;
  double last_event;
  double *p, *z, *zp, *g_ref, *g_max;
  int *mode;
};

static const char STATE_MAGIC[8] = {'C', 'O', 'S', 'I', 'M', 'F', 'M', 'U'};
#define STATE_VERSION 2u
#define STATE_ENDIAN 0x01020304u

static uint64_t token_hash(void) {
  uint64_t h = 1469598103934665603ull;
  const unsigned char *s = (const unsigned char *)fmu_token;
  while (*s) { h ^= *s++; h *= 1099511628211ull; }
  return h;
}

void fmu_state_free(fmu_state *s) {
  if (!s) return;
  free(s->p); free(s->z); free(s->zp); free(s->g_ref); free(s->g_max); free(s->mode);
  free(s);
}

static fmu_state *state_alloc(void) {
  fmu_state *s = (fmu_state *)calloc(1, sizeof(fmu_state));
  if (!s) return NULL;
  s->p = (double *)calloc(at_least1(fmu_n_params), sizeof(double));
  s->z = (double *)calloc(at_least1(fmu_n), sizeof(double));
  s->zp = (double *)calloc(at_least1(fmu_n), sizeof(double));
  s->g_ref = (double *)calloc(at_least1(fmu_n_events), sizeof(double));
  s->g_max = (double *)calloc(at_least1(fmu_n_events), sizeof(double));
  s->mode = (int *)calloc(at_least1(fmu_n_modes), sizeof(int));
  if (!s->p || !s->z || !s->zp || !s->g_ref || !s->g_max || !s->mode) { fmu_state_free(s); return NULL; }
  return s;
}

fmu_state *fmu_state_get(fmu_inst *m, fmu_state *s) {
  if (!s) s = state_alloc();
  if (!s) return NULL;
  s->phase = m->phase;
  s->solved = m->solved;
  s->t = m->t;
  s->n_events = m->n_events;
  s->te_next = m->te_next;
  s->last_event = m->last_event;
  memcpy(s->p, m->p, sizeof(double) * at_least1(fmu_n_params));
  memcpy(s->z, m->z, sizeof(double) * at_least1(fmu_n));
  memcpy(s->zp, m->zp, sizeof(double) * at_least1(fmu_n));
  memcpy(s->g_ref, m->g_ref, sizeof(double) * at_least1(fmu_n_events));
  memcpy(s->g_max, m->g_max, sizeof(double) * at_least1(fmu_n_events));
  memcpy(s->mode, m->mode, sizeof(int) * at_least1(fmu_n_modes));
  if (m->kind == FMU_CS && m->phase == PH_STEP) m->state_taken = 1;   /* fmu_cs_step: a restart point */
  return s;
}

int fmu_state_set(fmu_inst *m, const fmu_state *s) {
  fmu_phase before = m->phase;
  m->phase = (fmu_phase)s->phase;
  m->solved = s->solved;   /* the saved z, z' are the solution at the saved point */
  m->t = s->t;
  m->n_events = s->n_events;
  m->te_next = s->te_next;
  m->last_event = s->last_event;
  memcpy(m->p, s->p, sizeof(double) * at_least1(fmu_n_params));
  memcpy(m->z, s->z, sizeof(double) * at_least1(fmu_n));
  memcpy(m->zp, s->zp, sizeof(double) * at_least1(fmu_n));
  memcpy(m->g_ref, s->g_ref, sizeof(double) * at_least1(fmu_n_events));
  memcpy(m->g_max, s->g_max, sizeof(double) * at_least1(fmu_n_events));
  memcpy(m->mode, s->mode, sizeof(int) * at_least1(fmu_n_modes));
  /* the Newton rescue's last converged point is the restored one, never the discarded path's */
  m->have_good = m->solved;
  memcpy(m->z_good, m->z, sizeof(double) * at_least1(fmu_n));
  memcpy(m->zp_good, m->zp, sizeof(double) * at_least1(fmu_n));
  m->t_good = m->t;
  if (m->kind == FMU_CS && fmu_n > 0 && m->phase == PH_STEP) {
    /* the integrator restarts from the restored point (IDAReInit + consistent initialisation) */
    int rc = before == PH_STEP && m->cs ? fmu_cs_restart(m, 1) : fmu_cs_start(m);
    if (rc != 0) return FMU_ERROR;
  }
  return FMU_OK;
}

size_t fmu_state_size(void) {
  return 8 + 4 * 4 + 8 + 4 * 7 + 8 + 8 + 8 +
         sizeof(double) * (size_t)(fmu_n_params + 2 * fmu_n + 2 * fmu_n_events) + 4 * (size_t)fmu_n_modes;
}

#define PUT(ptr, len) do { memcpy(buf + off, (ptr), (len)); off += (len); } while (0)
#define GET(ptr, len) do { memcpy((ptr), buf + off, (len)); off += (len); } while (0)

int fmu_state_serialize(const fmu_state *s, char *buf, size_t size) {
  size_t off = 0;
  uint32_t u;
  int32_t i32[7];
  int64_t ev = s->n_events;
  uint64_t h = token_hash();
  int k;
  if (size < fmu_state_size()) return -1;
  PUT(STATE_MAGIC, 8);
  u = STATE_VERSION; PUT(&u, 4);
  u = STATE_ENDIAN; PUT(&u, 4);
  u = (uint32_t)sizeof(double); PUT(&u, 4);
  u = 0; PUT(&u, 4);
  PUT(&h, 8);
  i32[0] = fmu_n; i32[1] = fmu_n_params; i32[2] = fmu_n_modes; i32[3] = fmu_n_events;
  i32[4] = s->phase; i32[5] = s->solved; i32[6] = s->te_next;
  PUT(i32, sizeof(i32));
  PUT(&s->t, 8);
  PUT(&ev, 8);
  PUT(&s->last_event, 8);
  PUT(s->p, sizeof(double) * (size_t)fmu_n_params);
  PUT(s->z, sizeof(double) * (size_t)fmu_n);
  PUT(s->zp, sizeof(double) * (size_t)fmu_n);
  PUT(s->g_ref, sizeof(double) * (size_t)fmu_n_events);
  PUT(s->g_max, sizeof(double) * (size_t)fmu_n_events);
  for (k = 0; k < fmu_n_modes; k++) { int32_t md = s->mode[k]; PUT(&md, 4); }
  return 0;
}

fmu_state *fmu_state_deserialize(fmu_inst *m, const char *buf, size_t size) {
  size_t off = 0;
  char magic[8];
  uint32_t version, endian, dsize, pad;
  uint64_t h;
  int32_t i32[7];
  int64_t ev;
  int k;
  fmu_state *s;
  if (size != fmu_state_size()) {
    fmu_logf(m, FMU_ERROR, "logStatusError", "serialized FMU state of %zu bytes, expected %zu", size,
             fmu_state_size());
    return NULL;
  }
  GET(magic, 8);
  GET(&version, 4);
  GET(&endian, 4);
  GET(&dsize, 4);
  GET(&pad, 4);
  GET(&h, 8);
  GET(i32, sizeof(i32));
  if (memcmp(magic, STATE_MAGIC, 8) != 0 || version != STATE_VERSION || endian != STATE_ENDIAN ||
      dsize != sizeof(double) || h != token_hash() || i32[0] != fmu_n || i32[1] != fmu_n_params ||
      i32[2] != fmu_n_modes || i32[3] != fmu_n_events || i32[4] < PH_INSTANTIATED || i32[4] > PH_TERMINATED ||
      i32[6] < 0 || i32[6] > fmu_n_time_events) {
    fmu_logf(m, FMU_ERROR, "logStatusError",
             "serialized FMU state does not belong to this FMU (layout version, byte order or model differ)");
    return NULL;
  }
  s = state_alloc();
  if (!s) return NULL;
  s->phase = i32[4];
  s->solved = i32[5];
  s->te_next = i32[6];
  GET(&s->t, 8);
  GET(&ev, 8);
  GET(&s->last_event, 8);
  s->n_events = (long)ev;
  GET(s->p, sizeof(double) * (size_t)fmu_n_params);
  GET(s->z, sizeof(double) * (size_t)fmu_n);
  GET(s->zp, sizeof(double) * (size_t)fmu_n);
  GET(s->g_ref, sizeof(double) * (size_t)fmu_n_events);
  GET(s->g_max, sizeof(double) * (size_t)fmu_n_events);
  for (k = 0; k < fmu_n_modes; k++) { int32_t md; GET(&md, 4); s->mode[k] = md; }
  return s;
}
#undef PUT
#undef GET
