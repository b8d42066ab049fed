/* A minimal FMI 2.0 co-simulation master for the win64 DLL under Wine.
 *
 *   master.exe <dll> <guid> <resource URI> <stop> <step> <vr>... 
 *
 * Instantiates the model with the standard file:///Z:/... resource URI, runs it from 0 to
 * <stop> in steps of <step> and prints "t,value(vr1),value(vr2),..." for every point (Reals).
 * Log messages go to stderr. Exit code 0 on success, 1 on any FMI error. */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <windows.h>

typedef void *fmi2Component;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Boolean;
typedef int fmi2Status;
typedef void (*Logger)(void *, const char *, fmi2Status, const char *, const char *, ...);
typedef struct {
  Logger logger;
  void *(*allocateMemory)(size_t, size_t);
  void (*freeMemory)(void *);
  void (*stepFinished)(void *, fmi2Status);
  void *componentEnvironment;
} fmi2CallbackFunctions;

typedef fmi2Component (*Instantiate)(const char *, int, const char *, const char *, const fmi2CallbackFunctions *,
                                     fmi2Boolean, fmi2Boolean);
typedef fmi2Status (*Setup)(fmi2Component, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean, fmi2Real);
typedef fmi2Status (*Mode)(fmi2Component);
typedef fmi2Status (*GetReal)(fmi2Component, const fmi2ValueReference *, size_t, fmi2Real *);
typedef fmi2Status (*DoStep)(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean);
typedef void (*Free)(fmi2Component);

static void logger(void *env, const char *name, fmi2Status status, const char *category, const char *message, ...) {
  va_list args;
  va_start(args, message);
  fprintf(stderr, "[%s|%d|%s] ", name, status, category);
  vfprintf(stderr, message, args);
  fprintf(stderr, "\n");
  va_end(args);
}

static FARPROC need(HMODULE h, const char *name) {
  FARPROC f = GetProcAddress(h, name);
  if (!f) {
    fprintf(stderr, "the DLL does not export %s\n", name);
    exit(1);
  }
  return f;
}

int main(int argc, char **argv) {
  if (argc < 7) {
    fprintf(stderr, "usage: master <dll> <guid> <resource URI> <stop> <step> <vr>...\n");
    return 2;
  }
  HMODULE h = LoadLibraryA(argv[1]);
  if (!h) {
    fprintf(stderr, "cannot load %s (error %lu)\n", argv[1], GetLastError());
    return 1;
  }
  Instantiate instantiate = (Instantiate)need(h, "fmi2Instantiate");
  Setup setup = (Setup)need(h, "fmi2SetupExperiment");
  Mode enter = (Mode)need(h, "fmi2EnterInitializationMode"), exit_init = (Mode)need(h, "fmi2ExitInitializationMode");
  Mode terminate = (Mode)need(h, "fmi2Terminate");
  GetReal get = (GetReal)need(h, "fmi2GetReal");
  DoStep step = (DoStep)need(h, "fmi2DoStep");
  Free free_instance = (Free)need(h, "fmi2FreeInstance");

  fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
  fmi2Component c = instantiate("wine", 1 /* fmi2CoSimulation */, argv[2], argv[3], &cb, 0, 1);
  if (!c) {
    fprintf(stderr, "fmi2Instantiate failed\n");
    return 1;
  }
  double stop = atof(argv[4]), h_step = atof(argv[5]);
  int n = argc - 6;
  fmi2ValueReference vr[64];
  fmi2Real v[64];
  for (int i = 0; i < n && i < 64; i++) vr[i] = (fmi2ValueReference)atoi(argv[6 + i]);
  if (setup(c, 0, 0.0, 0.0, 1, stop) > 1 || enter(c) > 1 || exit_init(c) > 1) return 1;
  long steps = (long)(stop / h_step + 0.5);
  for (long k = 0; k <= steps; k++) {
    double t = k * h_step;
    if (get(c, vr, n, v) > 1) return 1;
    printf("%.17g", t);
    for (int i = 0; i < n; i++) printf(",%.17g", v[i]);
    printf("\n");
    if (k < steps && step(c, t, h_step, 1) > 1) return 1;
  }
  terminate(c);
  free_instance(c);
  return 0;
}
