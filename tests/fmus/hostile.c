/* Hostile FMUs for the isolation tests: Van der Pol (vanderpol.c) with one fault compiled in,
   -DHOSTILE=<kind> and -DAFTER=<n> (the fault strikes on call n + 1 of the derivatives or of the
   Co-Simulation step; instantiate faults strike at once):
     1 abort() in instantiate        2 write through NULL in instantiate
     3 write through NULL            4 _exit(0)                 5 an endless loop
     6 sleep(1000)                   (3-6 in the derivative call, or in doStep for Co-Simulation) */
#include <signal.h>
#include <stdlib.h>
#include <unistd.h>

#ifndef AFTER
#define AFTER 0
#endif

static long hostile_calls;
static volatile int *volatile hostile_null;

static void hostile_fault(void) {
  volatile unsigned long spin = 0;
  switch (HOSTILE) {
  case 3: *hostile_null = 1; break;
  case 4: _exit(0);
  case 5: for (;;) spin++;
  case 6: sleep(1000); break;
  default: break;
  }
}

#define HOOK_INSTANTIATE() \
  do { if (HOSTILE == 1) abort(); if (HOSTILE == 2) *hostile_null = 1; } while (0)
#define HOOK_DERIVATIVES() \
  do { if (HOSTILE >= 3 && ++hostile_calls > AFTER) hostile_fault(); } while (0)
#define HOOK_DOSTEP() HOOK_DERIVATIVES()

#include "vanderpol.c"
