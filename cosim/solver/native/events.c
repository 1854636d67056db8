/*
 * events.c -- the event table's interpreter (see events.h).
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "events.h"

static size_t at_least1(int k) { return (size_t)(k > 0 ? k : 1); }

int cosim_events_init(cosim_interp *E, int n_groups, int warn, int max, double window) {
  cosim_chatter *C = &E->chatter;
  C->n_groups = n_groups > 0 ? n_groups : 0;
  C->cap = (max > warn ? max : warn) + 1;
  if (C->cap < 1) C->cap = 1;
  C->warn = warn;
  C->max = max;
  C->window = window;
  C->count = (int *)calloc(at_least1(n_groups), sizeof(int));
  C->head = (int *)calloc(at_least1(n_groups), sizeof(int));
  C->times = (double *)calloc(at_least1(n_groups) * (size_t)C->cap, sizeof(double));
  if (!C->count || !C->head || !C->times) return -1;
  cosim_events_restart(E);
  return 0;
}

void cosim_events_free(cosim_interp *E) {
  free(E->chatter.count);
  free(E->chatter.head);
  free(E->chatter.times);
  E->chatter.count = E->chatter.head = NULL;
  E->chatter.times = NULL;
}

void cosim_events_restart(cosim_interp *E) {
  E->n_events = E->spurious = E->time_events = 0;
  E->warn_event = E->fail_event = -1;
  E->warn_time = NAN;
  memset(E->chatter.count, 0, sizeof(int) * at_least1(E->chatter.n_groups));
  memset(E->chatter.head, 0, sizeof(int) * at_least1(E->chatter.n_groups));
}

/* one more event of chatter group g at t; nonzero: stop */
static int chatter_check(cosim_interp *E, int g, int ev, double t) {
  cosim_chatter *C = &E->chatter;
  double *ts = C->times + (size_t)g * C->cap;
  int c, cnt = 0;
  ts[C->head[g]] = t;
  C->head[g] = (C->head[g] + 1) % C->cap;
  if (C->count[g] < C->cap) C->count[g]++;
  for (c = 0; c < C->count[g]; c++)
    if (t - ts[c] <= C->window) cnt++;
  if (C->warn > 0 && cnt > C->warn && E->warn_event < 0) {
    E->warn_event = ev;
    E->warn_time = t;
  }
  if (C->max > 0 && cnt > C->max) {
    snprintf(E->message, E->message_size,
             "chattering: chatter group %d fired %d times within %g s (event %d, t=%.17g)", g, cnt,
             C->window, ev, t);
    E->fail_event = ev;
    return 1;
  }
  return 0;
}

/* the mode transition of action a: 1 taken, 0 none declared, -1 none from the current mode */
static int transition(cosim_interp *E, int a) {
  const cosim_event_table *T = E->table;
  int slot = T->act_slot[a], j;
  if (slot < 0) return 0;
  for (j = T->act_trans_start[a]; j < T->act_trans_start[a] + T->act_trans_count[a]; j++)
    if (T->trans_from[j] == E->mode[slot]) {
      E->mode[slot] = T->trans_to[j];
      return 1;
    }
  return -1;
}

int cosim_event_act(cosim_interp *E, int ev, int action, const cosim_event_point *at, int *stop) {
  const cosim_event_table *T = E->table;
  int changed = transition(E, action), g = T->act_chatter[action];
  if (changed < 0) return -1;
  if (T->act_reset[action] >= 0) {
    cosim_reset(E->ctx, T->act_reset[action], at->t, at->y, at->yp);
    changed = 1;
  }
  if (T->act_block[action] >= 0 && E->block_update) {
    int c = E->block_update(E->owner, T->act_block[action], at);
    if (c < 0) {
      *stop = COSIM_BLOCK_FAILED;
      return changed;
    }
    changed |= c;
  }
  if (E->n_events >= E->max_events) {
    snprintf(E->message, E->message_size, "event log full (max_events=%ld) at t=%.17g (event %d)",
             E->max_events, at->t, ev);
    E->fail_event = ev;
    *stop = COSIM_EVENT_LOG_FULL;
    return changed;
  }
  if (g >= 0 && g < E->chatter.n_groups && chatter_check(E, g, ev, at->t)) *stop = COSIM_CHATTER;
  return changed;
}

void cosim_event_log(cosim_interp *E, int ev, int dir, double t, int changed) {
  E->n_events++;
  if (E->logged) E->logged(E->owner, ev, dir, t, changed);
}

int cosim_roots_handle(cosim_interp *E, const int *found, const cosim_event_point *at, int *stop) {
  int i, changed = 0;
  for (i = 0; i < E->table->n_root && !*stop; i++) {
    int c;
    if (found[i] == 0) continue;
    c = cosim_event_act(E, i, E->table->ev_action[i], at, stop);
    if (c < 0) { E->spurious++; continue; }
    if (*stop == COSIM_EVENT_LOG_FULL) break;
    changed |= c;
    cosim_event_log(E, i, found[i], at->t, c);
  }
  return changed;
}

static int time_event_due(const cosim_event_table *T, int k, double t_due, double t_stop) {
  return k < T->n_time && T->te_time[k] <= t_due && T->te_time[k] < t_stop;
}

int cosim_time_events_handle(cosim_interp *E, int *next, double t_due, double t_stop,
                             const cosim_event_point *at, int logged, int *stop) {
  const cosim_event_table *T = E->table;
  int any = 0;
  while (time_event_due(T, *next, t_due, t_stop) && !(logged && *stop)) {
    int id = T->n_root + *next, ignored = 0;
    int c = cosim_event_act(E, id, T->te_action[*next], at, logged ? stop : &ignored);
    (*next)++;
    if (!logged) {   /* acting on an initial state: not an event of the run */
      any |= c >= 0;
      continue;
    }
    E->time_events++;
    if (c < 0) { E->spurious++; continue; }
    if (*stop == COSIM_EVENT_LOG_FULL) break;
    any = 1;
    cosim_event_log(E, id, 0, at->t, c);
  }
  return any;
}
