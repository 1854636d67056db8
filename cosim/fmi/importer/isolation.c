/*
 * isolation.c -- an FMU's code in a worker process (cosim/fmi/importer/worker.py).
 *
 * Parent side: a cosim_block (cosim_model.h) whose functions copy their arguments into a shared
 * memory segment, write one byte to the worker's command pipe and wait for its one-byte answer
 * with poll(): a worker that dies (a signal, abort(), _exit()) closes the answer pipe, a hung one
 * meets the deadline (--max-wall) or a signal (Python's wakeup fd: Ctrl-C, SIGTERM), then is
 * killed. The block then fails with a message naming the FMU, the FMI call in progress (the
 * worker writes its index before every call, me_block.c's trace) and the signal or exit status.
 *
 * Worker side: cosim_iso_serve() answers the commands with the FMU's own me_block (native
 * backend) or a Python callback (the reference backend's FmpyBlock); cosim_iso_guard() makes the
 * worker die with its parent (PR_SET_PDEATHSIG) and remove the FMU's folder when it does.
 */
#define _GNU_SOURCE
#include <errno.h>
#include <ftw.h>
#include <math.h>
#include <poll.h>
#include <signal.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "cosim_model.h"

enum { C_RESIDUAL = 1, C_JACOBIAN, C_EVENTS, C_UPDATE, C_NEXT, C_START, C_QUIT };
#define R_NO_JACOBIAN 3   /* the Python path's jacobian() returned None: finite differences */
#define MSG 4096

typedef struct {
  double t, cj, ret;
  int cmd, path, rc, changed;
  int trace;            /* index of the FMI function in progress (me_block.c's table), -1 none, -2 pytrace */
  int n_dep, n_rows, n_out;
  char pytrace[64];
  char message[MSG];
} iso_shm;

#define DATA_OFFSET ((sizeof(iso_shm) + 63) / 64 * 64)

size_t cosim_iso_size(int n_dep, int n_out) {
  return DATA_OFFSET + sizeof(double) * (size_t)(2 * n_dep + n_out + 1);
}
int cosim_iso_data_offset(void) { return (int)DATA_OFFSET; }
int cosim_iso_message_offset(void) { return (int)offsetof(iso_shm, message); }

void *cosim_iso_map(int fd, size_t size) {
  void *p = mmap(NULL, size, PROT_READ | PROT_WRITE, MAP_SHARED, fd, 0);
  return p == MAP_FAILED ? NULL : p;
}

/* ---- limits shared by every proxy of the process (set around a run by worker.py) ---- */
double cosim_iso_deadline = INFINITY;   /* CLOCK_MONOTONIC seconds */
int cosim_iso_wakeup_fd = -1;           /* Python's signal wakeup fd (read end), -1 none */
long cosim_iso_round_trips = 0;         /* calls answered by workers (benchmarks/fmu_isolation.py) */

static double now(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* ---- parent side ---- */
typedef struct {
  cosim_block blk;
  iso_shm *shm;
  size_t size;
  double *x, *xp, *out;
  int fd_cmd, fd_resp, pid, dead, reaped;
  const char *const *calls;  /* names of the trace indices (kept alive by worker.py) */
  int n_calls;
  char name[512];
  char message[MSG + 1024];
} iso_proxy;

static const char *CMD_NAMES[] = {"", "residual", "jacobian", "event indicators", "event update",
                                  "next time event", "start", "quit"};

static const char *call_name(const iso_proxy *P, char *buf, size_t n) {
  int k = P->shm->trace;
  if (k == -2 && P->shm->pytrace[0]) {
    snprintf(buf, n, "%.63s", P->shm->pytrace);
    return buf;
  }
  if (k >= 0 && k < P->n_calls && P->calls[k]) return P->calls[k];
  return "the adapter, outside any FMI call";
}

static const char *signal_name(int sig) {
  switch (sig) {
  case SIGSEGV: return "SIGSEGV";
  case SIGBUS: return "SIGBUS";
  case SIGABRT: return "SIGABRT";
  case SIGFPE: return "SIGFPE";
  case SIGILL: return "SIGILL";
  case SIGKILL: return "SIGKILL";
  case SIGTERM: return "SIGTERM";
  default: return "signal";
  }
}

/* the worker is gone (or is killed, why != NULL): the block's message says how, in which call */
static void end_worker(iso_proxy *P, const char *why) {
  char buf[80], status[96];
  int st = 0;
  const char *fn = call_name(P, buf, sizeof(buf));
  int cmd = P->shm->cmd;
  if (why) kill(P->pid, SIGKILL);
  if (why) snprintf(status, sizeof(status), "%s", why);
  else if (!P->reaped && waitpid(P->pid, &st, 0) == P->pid && WIFSIGNALED(st))
    snprintf(status, sizeof(status), "crashed (%s, signal %d)", signal_name(WTERMSIG(st)), WTERMSIG(st));
  else if (WIFEXITED(st)) snprintf(status, sizeof(status), "exited (status %d)", WEXITSTATUS(st));
  else snprintf(status, sizeof(status), "ended");
  if (why) waitpid(P->pid, &st, 0);
  P->reaped = 1;
  snprintf(P->message, sizeof(P->message), "%s %s in %s (%s, t = %.9g s)", P->name, status, fn,
           cmd > 0 && cmd <= C_QUIT ? CMD_NAMES[cmd] : "?", P->shm->t);
  P->dead = 1;
}

/* Python writes the number of every signal it handles to its wakeup fd: SIGINT or SIGTERM among them */
static int interrupted(void) {
  unsigned char buf[64];
  ssize_t n, k;
  int seen = 0;
  if (cosim_iso_wakeup_fd < 0) return 0;
  while ((n = read(cosim_iso_wakeup_fd, buf, sizeof(buf))) > 0)   /* non-blocking: drained */
    for (k = 0; k < n; k++) seen |= buf[k] == SIGINT || buf[k] == SIGTERM;
  return seen;
}

static int wait_answer(iso_proxy *P) {
  for (;;) {
    struct pollfd fds[2] = {{P->fd_resp, POLLIN, 0}, {cosim_iso_wakeup_fd, POLLIN, 0}};
    double left = cosim_iso_deadline - now();
    int ms = isfinite(left) ? (left <= 0 ? 0 : (int)fmin(ceil(left * 1e3), 1e9)) : -1;
    int r = poll(fds, cosim_iso_wakeup_fd >= 0 ? 2 : 1, ms);
    char c;
    if (r < 0 && errno == EINTR) continue;
    if (r == 0) {
      end_worker(P, "was killed at the wall-clock limit (--max-wall)");
      return 1;
    }
    if (r > 0 && cosim_iso_wakeup_fd >= 0 && (fds[1].revents & POLLIN) && interrupted()) {
      end_worker(P, "was killed: interrupted (SIGINT/SIGTERM)");
      return 1;
    }
    if (r > 0 && fds[0].revents) {
      ssize_t n = read(P->fd_resp, &c, 1);
      if (n == 1) return 0;
      if (n < 0 && errno == EINTR) continue;
      end_worker(P, NULL);
      return 1;
    }
  }
}

static int round_trip(iso_proxy *P, int cmd, int path) {
  char c = (char)cmd;
  if (P->dead) return 1;
  P->shm->cmd = cmd;
  P->shm->path = path;
  P->shm->trace = -1;
  P->shm->pytrace[0] = 0;
  while (write(P->fd_cmd, &c, 1) != 1) {
    if (errno != EINTR) {
      end_worker(P, NULL);
      return 1;
    }
  }
  if (wait_answer(P)) return 1;
  cosim_iso_round_trips++;
  if (P->shm->rc != 0 && P->shm->rc != R_NO_JACOBIAN)   /* a failure or a terminate: the worker says why */
    snprintf(P->message, sizeof(P->message), "%.*s", MSG, P->shm->message);
  return P->shm->rc;
}

static void put(iso_proxy *P, double t, const double *x, const double *xp) {
  size_t nd = (size_t)P->shm->n_dep;
  P->shm->t = t;
  if (x) memcpy(P->x, x, nd * sizeof(double));
  if (xp) memcpy(P->xp, xp, nd * sizeof(double));
}

/* the one entry of both paths: cmd on (t, cj, x, xp); out gets the command's values; x is updated
   in place by event update and start (*changed = 1) */
int cosim_iso_call(void *self, int path, int cmd, double t, double cj, double *x, const double *xp,
                   double *out, int *changed) {
  iso_proxy *P = (iso_proxy *)self;
  int rc, n = 0;
  put(P, t, x, xp);
  P->shm->cj = cj;
  P->shm->changed = 0;
  rc = round_trip(P, cmd, path);
  if (cmd == C_RESIDUAL) n = P->shm->n_rows;
  else if (cmd == C_JACOBIAN) n = P->shm->n_rows * P->shm->n_dep;
  else if (cmd == C_EVENTS) n = P->blk.n_ev;
  else if (cmd == C_NEXT) {
    if (out) out[0] = rc ? INFINITY : P->shm->ret;
    return rc;
  }
  if ((rc == 0 || rc == COSIM_BLOCK_TERMINATE) && (cmd == C_UPDATE || cmd == C_START)) {
    if (changed) *changed = P->shm->changed;
    if (P->shm->changed && x) memcpy(x, P->x, (size_t)P->shm->n_dep * sizeof(double));
  }
  if (rc == 0 && out && n) memcpy(out, P->out, (size_t)n * sizeof(double));
  return rc;
}

static int p_residual(void *s, double t, const double *x, const double *xp, double *res) {
  return cosim_iso_call(s, 0, C_RESIDUAL, t, 0.0, (double *)x, xp, res, NULL);
}
static int p_jacobian(void *s, double t, const double *x, const double *xp, double cj, double *J) {
  return cosim_iso_call(s, 0, C_JACOBIAN, t, cj, (double *)x, xp, J, NULL);
}
static int p_events(void *s, double t, const double *x, const double *xp, double *g) {
  return cosim_iso_call(s, 0, C_EVENTS, t, 0.0, (double *)x, xp, g, NULL);
}
static int p_update(void *s, double t, double *x, int *changed) {
  return cosim_iso_call(s, 0, C_UPDATE, t, 0.0, x, NULL, NULL, changed);
}
static int p_start(void *s, double t0, double *x, int *changed) {
  return cosim_iso_call(s, 0, C_START, t0, 0.0, x, NULL, NULL, changed);
}
static double p_next(void *s, double t) {
  double v = INFINITY;
  cosim_iso_call(s, 0, C_NEXT, t, 0.0, NULL, NULL, &v, NULL);
  return v;
}
static const char *p_message(void *s) { return ((iso_proxy *)s)->message; }

/* asks the worker to quit (worker.py waits for it and removes the folder) */
static void p_free(void *s) {
  iso_proxy *P = (iso_proxy *)s;
  char c = C_QUIT;
  if (!P->dead) {
    P->shm->cmd = C_QUIT;
    if (write(P->fd_cmd, &c, 1) != 1) P->dead = 1;
  }
  close(P->fd_cmd);
  close(P->fd_resp);
  munmap(P->shm, P->size);
  free(P);
}

/* flags: 1 jacobian, 2 events, 4 next_time, 8 start, 16 quiet_next_time */
cosim_block *cosim_iso_proxy(void *shm, size_t size, int fd_cmd, int fd_resp, int pid, int n_rows, int n_dep,
                             int n_ev, int flags, const char *name, const char *const *calls, int n_calls) {
  iso_proxy *P = (iso_proxy *)calloc(1, sizeof(iso_proxy));
  char *base = (char *)shm;
  if (!P || !shm) {
    free(P);
    return NULL;
  }
  P->shm = (iso_shm *)shm;
  P->size = size;
  P->x = (double *)(base + DATA_OFFSET);
  P->xp = P->x + n_dep;
  P->out = P->xp + n_dep;
  P->fd_cmd = fd_cmd;
  P->fd_resp = fd_resp;
  P->pid = pid;
  P->calls = calls;
  P->n_calls = n_calls;
  snprintf(P->name, sizeof(P->name), "%s", name);
  P->shm->n_dep = n_dep;
  P->shm->n_rows = n_rows;
  P->blk.self = P;
  P->blk.n_rows = n_rows;
  P->blk.n_dep = n_dep;
  P->blk.n_ev = n_ev;
  P->blk.residual = p_residual;
  P->blk.jacobian = (flags & 1) ? p_jacobian : NULL;
  P->blk.events = (flags & 2) ? p_events : NULL;
  P->blk.event_update = p_update;
  P->blk.next_time = (flags & 4) ? p_next : NULL;
  P->blk.start = (flags & 8) ? p_start : NULL;
  P->blk.quiet_next_time = (flags & 16) != 0;
  P->blk.message = p_message;
  P->blk.free = p_free;
  return &P->blk;
}

/* ---- worker side ---- */
typedef int (*iso_python)(int cmd);

static int dispatch(cosim_block *B, iso_shm *S, double *x, double *xp, double *out) {
  int ch = 0, rc = 0;
  switch (S->cmd) {
  case C_RESIDUAL: return B->residual(B->self, S->t, x, xp, out);
  case C_JACOBIAN: return B->jacobian ? B->jacobian(B->self, S->t, x, xp, S->cj, out) : 1;
  case C_EVENTS: return B->events ? B->events(B->self, S->t, x, xp, out) : 0;
  case C_UPDATE: rc = B->event_update(B->self, S->t, x, &ch); break;
  case C_START: rc = B->start ? B->start(B->self, S->t, x, &ch) : 0; break;
  case C_NEXT: S->ret = B->next_time ? B->next_time(B->self, S->t) : INFINITY; return 0;
  default: return 1;
  }
  S->changed = ch;
  return rc;
}

/* answers commands until the parent says quit or goes away (its end of the pipe closes) */
int cosim_iso_serve(cosim_block *B, void *shm, int fd_cmd, int fd_resp, iso_python python) {
  iso_shm *S = (iso_shm *)shm;
  double *x = (double *)((char *)shm + DATA_OFFSET), *xp = x + S->n_dep, *out = xp + S->n_dep;
  for (;;) {
    char c;
    ssize_t r = read(fd_cmd, &c, 1);
    int rc;
    if (r < 0 && errno == EINTR) continue;
    if (r <= 0 || S->cmd == C_QUIT) return 0;
    S->message[0] = 0;
    S->changed = 0;
    rc = S->path ? python(S->cmd) : dispatch(B, S, x, xp, out);
    if (rc && !S->path && B->message) snprintf(S->message, MSG, "%s", B->message(B->self));
    S->trace = -1;
    S->rc = rc;
    while (write(fd_resp, &c, 1) != 1)
      if (errno != EINTR) return 1;
  }
}

static char guard_folder[4096];

static int remove_entry(const char *path, const struct stat *sb, int flag, struct FTW *ftw) {
  (void)sb; (void)flag; (void)ftw;
  remove(path);   /* what cannot be removed stays: go on with the rest */
  return 0;
}

static void on_parent_death(int sig) {
  (void)sig;
  if (guard_folder[0]) nftw(guard_folder, remove_entry, 16, FTW_DEPTH | FTW_PHYS);
  _exit(143);
}

/* the worker dies (SIGTERM) when its parent does, removing the FMU's folder; 0 if the parent is
   already gone */
int cosim_iso_guard(const char *folder, int parent) {
  struct sigaction sa;
  memset(&sa, 0, sizeof(sa));
  snprintf(guard_folder, sizeof(guard_folder), "%s", folder);
  sa.sa_handler = on_parent_death;
  sigaction(SIGTERM, &sa, NULL);
  prctl(PR_SET_PDEATHSIG, SIGTERM);
  return getppid() == parent;
}

/* the trace word me_block.c writes the index of each FMI function to before calling it */
int *cosim_iso_trace(void *shm) { return &((iso_shm *)shm)->trace; }
