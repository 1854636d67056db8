/* Test hook: when the library is loaded, append a line to $COSIM_TEST_FMU_MARKER (if set), so the
   refusal tests can prove that a refused FMU's code was never loaded. */
#include <stdio.h>
__attribute__((constructor)) static void cosim_test_loaded(void) {
  const char *p = getenv("COSIM_TEST_FMU_MARKER");
  if (p && *p) {
    FILE *f = fopen(p, "a");
    if (f) { fputs("loaded\n", f); fclose(f); }
  }
}
