/* A minimal FMI 3.0 co-simulation master in C, to run an FMU binary of another architecture or
 * system under QEMU user mode or Wine (and natively, for the reference):
 *
 *   master3 <library> <instantiation token> <resource path> <stop> <step> <vr>...
 *
 * Instantiates the model, runs it from 0 to <stop> in steps of <step> and prints
 * "t,value(vr1),value(vr2),..." for every communication point (Float64, %.17g, so that the
 * output is the binary value). Log messages go to stderr. Exit code 0 on success, 1 on any
 * FMI error. The prototypes are written here from the FMI 3.0 standard's function types. */
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#ifdef _WIN32
#include <windows.h>
static void *open_library(const char *path) { return (void *)LoadLibraryA(path); }
static void *symbol(void *lib, const char *name) { return (void *)GetProcAddress((HMODULE)lib, name); }
static const char *load_error(void) { return "LoadLibrary failed"; }
#else
#include <dlfcn.h>
static void *open_library(const char *path) { return dlopen(path, RTLD_NOW | RTLD_LOCAL); }
static void *symbol(void *lib, const char *name) { return dlsym(lib, name); }
static const char *load_error(void) { return dlerror(); }
#endif

typedef void *fmi3Instance;
typedef uint32_t fmi3ValueReference;
typedef int fmi3Status;
typedef void (*LogMessage)(void *, fmi3Status, const char *, const char *);
typedef fmi3Instance (*InstantiateCS)(const char *, const char *, const char *, bool, bool, bool, bool,
                                      const fmi3ValueReference *, size_t, void *, LogMessage, void *);
typedef fmi3Status (*EnterInit)(fmi3Instance, bool, double, double, bool, double);
typedef fmi3Status (*Mode)(fmi3Instance);
typedef fmi3Status (*GetFloat64)(fmi3Instance, const fmi3ValueReference *, size_t, double *, size_t);
typedef fmi3Status (*DoStep)(fmi3Instance, double, double, bool, bool *, bool *, bool *, double *);
typedef void (*Free)(fmi3Instance);
typedef const char *(*Version)(void);

static void log_message(void *env, fmi3Status status, const char *category, const char *message) {
  (void)env;
  fprintf(stderr, "[%d|%s] %s\n", status, category, message);
}

static void *need(void *lib, const char *name) {
  void *f = symbol(lib, name);
  if (!f) {
    fprintf(stderr, "the library does not export %s\n", name);
    exit(1);
  }
  return f;
}

#define CHECK(call)                                           \
  do {                                                        \
    if ((call) > 1) {                                         \
      fprintf(stderr, "%s failed at t = %g\n", #call, t);     \
      return 1;                                               \
    }                                                         \
  } while (0)

int main(int argc, char **argv) {
  if (argc < 7) {
    fprintf(stderr, "usage: %s <library> <token> <resources> <stop> <step> <vr>...\n", argv[0]);
    return 2;
  }
  void *lib = open_library(argv[1]);
  if (!lib) {
    fprintf(stderr, "%s: %s\n", argv[1], load_error());
    return 1;
  }
  Version version = (Version)need(lib, "fmi3GetVersion");
  InstantiateCS instantiate = (InstantiateCS)need(lib, "fmi3InstantiateCoSimulation");
  EnterInit enter_init = (EnterInit)need(lib, "fmi3EnterInitializationMode");
  Mode exit_init = (Mode)need(lib, "fmi3ExitInitializationMode");
  Mode terminate = (Mode)need(lib, "fmi3Terminate");
  GetFloat64 get = (GetFloat64)need(lib, "fmi3GetFloat64");
  DoStep do_step = (DoStep)need(lib, "fmi3DoStep");
  Free free_instance = (Free)need(lib, "fmi3FreeInstance");
  fprintf(stderr, "FMI version %s\n", version());

  double stop = atof(argv[4]), h = atof(argv[5]), t = 0.0;
  size_t n = (size_t)(argc - 6);
  fmi3ValueReference *vr = malloc(n * sizeof *vr);
  double *values = malloc(n * sizeof *values);
  for (size_t i = 0; i < n; i++) vr[i] = (fmi3ValueReference)strtoul(argv[6 + i], NULL, 10);

  fmi3Instance c = instantiate("master3", argv[2], argv[3], false, true, false, false, NULL, 0, NULL, log_message, NULL);
  if (!c) {
    fprintf(stderr, "instantiation failed\n");
    return 1;
  }
  CHECK(enter_init(c, false, 0.0, 0.0, true, stop));
  CHECK(exit_init(c));
  long steps = (long)(stop / h + 0.5);
  for (long k = 0; k <= steps; k++) {
    t = k * h;
    CHECK(get(c, vr, n, values, n));
    printf("%.17g", t);
    for (size_t i = 0; i < n; i++) printf(",%.17g", values[i]);
    printf("\n");
    if (k < steps) {
      bool event, terminate_now, early;
      double last;
      CHECK(do_step(c, t, h, true, &event, &terminate_now, &early, &last));
    }
  }
  CHECK(terminate(c));
  free_instance(c);
  free(vr);
  free(values);
  return 0;
}
