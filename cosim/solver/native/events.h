/*
 * events.h -- the one interpreter of the model's event table, shared by the native IDA driver
 * (ida_driver.c, hence a Co-Simulation FMU) and the Model Exchange runtime of an exported FMU
 * (cosim/fmi/exporter/runtime/fmu_model.c).
 *
 * The table (cosim.compiler.codegen writes it; cosim/solver/reference.py reads the same arrays):
 * root events 0 .. n_root-1 (indicators crossing zero), then time events n_root + k at te_time[k]
 * in time order; every event names an action. An action may take a mode slot from one of its
 * listed modes to another (a transition from none of them: the event is spurious, ignored and not
 * logged), apply a state reset, ask an external block to update its states, and count in a chatter
 * group. Who detects a root (IDA's root finding, or the FMU's sign test) and who restarts the
 * integrator after a change is the caller's business; what an event does is decided here only.
 */
#ifndef COSIM_EVENTS_H
#define COSIM_EVENTS_H

#include "cosim_model.h"

typedef struct {
  int n_root;                 /* root events; time events are numbered after them */
  const int *ev_action;       /* action of root event i */
  int n_time;                 /* time events */
  const double *te_time;      /* their times, ascending */
  const int *te_action;       /* their actions */
  /* actions: mode slot (-1: none) and its transitions trans_from -> trans_to
     [act_trans_start, + act_trans_count), reset (-1: none), external block (-1: none),
     chatter group (-1: none) */
  const int *act_slot, *act_trans_start, *act_trans_count, *trans_from, *trans_to;
  const int *act_reset, *act_block, *act_chatter;
} cosim_event_table;

/* The chatter guard: events of one group counted over a sliding window of times. */
typedef struct {
  int n_groups, cap;          /* groups; remembered times per group (max(warn, max) + 1) */
  int warn, max;              /* more than warn in the window: a warning; more than max: stop */
  double window;              /* s */
  int *count, *head;          /* per group: times remembered, next slot of the ring */
  double *times;              /* n_groups * cap */
} cosim_chatter;

/* An event's action on the caller's data. y, yp are the caller's scaled state (z, z'). */
typedef struct {
  double t;
  double *y, *yp;
} cosim_event_point;

typedef struct cosim_interp {
  const cosim_event_table *table;
  const cosim_ctx *ctx;       /* the model context; ctx->mode is the live mode array */
  int *mode;                  /* the same array, writable */
  cosim_chatter chatter;      /* n_groups 0: no guard */
  long max_events;            /* the log holds at most this many events */
  /* optional: an external block's event update (action's act_block); 1 changed, 0 not, -1 failed
     (the hook writes the message) */
  int (*block_update)(void *owner, int block, const cosim_event_point *at);
  /* optional: every event that acted (not spurious) and is logged; changed: it changed the state */
  void (*logged)(void *owner, int ev, int dir, double t, int changed);
  void *owner;
  char *message;              /* where the reason for a stop is written */
  size_t message_size;
  /* counts since cosim_events_restart */
  long n_events, spurious, time_events;
  int warn_event, fail_event; /* -1: none */
  double warn_time;           /* NaN: none */
} cosim_interp;

/* Allocates the chatter guard's memory (n_groups may be 0); 0 on success, -1 out of memory. The
   other fields are the caller's to set. */
int cosim_events_init(cosim_interp *E, int n_groups, int warn, int max, double window);
void cosim_events_free(cosim_interp *E);
/* Forgets the counts, the chatter history and the warnings (a new run). */
void cosim_events_restart(cosim_interp *E);

/* The action of event ev: 1 if it changed a mode or the state, 0 if not, -1 if spurious (ignored,
   not logged). *stop becomes a COSIM_* status to end the run (a block failed, the log is full, the
   group chatters); the changes made are kept. */
int cosim_event_act(cosim_interp *E, int ev, int action, const cosim_event_point *at, int *stop);

/* The root events found (found[i] != 0: the crossing's direction), in index order, until a stop;
   each that acts is logged. Returns 1 if any changed the state or a mode. */
int cosim_roots_handle(cosim_interp *E, const int *found, const cosim_event_point *at, int *stop);

/* The time events from *next on whose time is at most t_due and below t_stop, in order, until a
   stop, at at->t; *next moves past each. logged 0: they act on an initial state (not logged, not
   counted, stops ignored). Returns 1 if any acted. */
int cosim_time_events_handle(cosim_interp *E, int *next, double t_due, double t_stop,
                             const cosim_event_point *at, int logged, int *stop);

/* Logs event ev (counted; the owner's hook told). */
void cosim_event_log(cosim_interp *E, int ev, int dir, double t, int changed);

#endif
