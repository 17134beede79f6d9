/*
 * The FMU's binaries/linux64/<model>.so: a loader for the export library (vskwalk_fmi2.c,
 * beside it as vskwalk_fmi2.so), so that a C host needs neither LD_PRELOAD nor PYTHONPATH.
 *
 * The export library calls the Python C API, so it can only be loaded into a process that
 * has libpython. A Python host has it; in a C host, at the first fmi2Instantiate, this
 * loader reads <resources>/vskwalk_python.txt (written by fmus/build.py: the libpython the
 * FMUs were built with, its home (sys.base_prefix), then the site-packages folders of that
 * Python, one per line), sets PYTHONHOME and PYTHONPATH where the host set none (else the
 * embedded Python would take the standard library of whichever python3 is on PATH), and
 * loads libpython with its symbols global.
 * It then loads the export library and forwards every FMI call to it. The loader itself
 * uses no Python symbol, only the C library (dlopen, dladdr). The export library is linked
 * with -Bsymbolic, so its calls never land in the loader's functions of the same names.
 */
#define _GNU_SOURCE
#include <ctype.h>
#include <dlfcn.h>
#include <limits.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "vskwalk_fmi2_uri.h"

#define EXPORT __attribute__((visibility("default")))

typedef void *fmi2Component;
typedef void *fmi2FMUstate;
typedef unsigned int fmi2ValueReference;
typedef int fmi2Status;
typedef void (*fmi2CallbackLogger)(void *, const char *, int, const char *, const char *, ...);
typedef struct {
    const fmi2CallbackLogger logger;
    void *allocateMemory, *freeMemory, *stepFinished;
    void *componentEnvironment;
} fmi2CallbackFunctions;
enum { fmi2Error = 3 };

static void *library;
static pthread_mutex_t loading = PTHREAD_MUTEX_INITIALIZER;
static char own_folder[PATH_MAX];   /* absolute: the host may change directory later */

__attribute__((constructor)) static void find_own_folder(void)
{
    Dl_info self;
    char resolved[PATH_MAX];
    if (dladdr((void *)find_own_folder, &self) != 0 && self.dli_fname != NULL
        && realpath(self.dli_fname, resolved) != NULL) {
        char *slash = strrchr(resolved, '/');
        if (slash != NULL) {
            *slash = 0;
            snprintf(own_folder, sizeof own_folder, "%s", resolved);
        }
    }
}

/* Load libpython (when the process has none) and the export library; NULL and a message
 * in `error` on failure. Called with `loading` held. */
static void *load_locked(const char *resource_uri, char *error, size_t size)
{
    if (library != NULL)
        return library;
    if (dlsym(RTLD_DEFAULT, "Py_IsInitialized") == NULL && resource_uri != NULL) {
        char *resources = path_from_uri(resource_uri);
        char file[4096], line[4096], pythonpath[16384] = "";
        snprintf(file, sizeof file, "%s/vskwalk_python.txt", resources ? resources : ".");
        free(resources);
        FILE *f = fopen(file, "r");
        if (f == NULL) {
            snprintf(error, size, "no Python in this process and no %s to find one (preload "
                     "libpython, docs/fmus.md)", file);
            return NULL;
        }
        char libpython[4096] = "", home[4096] = "";
        if (fgets(libpython, sizeof libpython, f) != NULL)
            libpython[strcspn(libpython, "\r\n")] = 0;
        if (fgets(home, sizeof home, f) != NULL)
            home[strcspn(home, "\r\n")] = 0;
        while (fgets(line, sizeof line, f) != NULL) {
            line[strcspn(line, "\r\n")] = 0;
            if (line[0] == 0)
                continue;
            if (pythonpath[0])
                strncat(pythonpath, ":", sizeof pythonpath - strlen(pythonpath) - 1);
            strncat(pythonpath, line, sizeof pythonpath - strlen(pythonpath) - 1);
        }
        fclose(f);
        if (libpython[0] == 0) {
            snprintf(error, size, "no Python in this process, and the Python the FMU was built "
                     "with has no shared libpython to load (%s): preload one", file);
            return NULL;
        }
        if (home[0])
            setenv("PYTHONHOME", home, 0);            /* the host's own settings win */
        if (pythonpath[0])
            setenv("PYTHONPATH", pythonpath, 0);
        if (dlopen(libpython, RTLD_NOW | RTLD_GLOBAL) == NULL) {
            snprintf(error, size, "cannot load %s: %s", libpython, dlerror());
            return NULL;
        }
    }
    if (own_folder[0] == 0) {
        snprintf(error, size, "cannot find the FMU's binaries folder");
        return NULL;
    }
    char path[PATH_MAX + 32];
    snprintf(path, sizeof path, "%s/vskwalk_fmi2.so", own_folder);
    void *loaded = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (loaded == NULL)
        snprintf(error, size, "cannot load the export library %s: %s", path, dlerror());
    library = loaded;
    return library;
}

static void *load(const char *resource_uri, char *error, size_t size)
{
    pthread_mutex_lock(&loading);
    void *loaded = load_locked(resource_uri, error, size);
    pthread_mutex_unlock(&loading);
    return loaded;
}

static void *function(const char *name)
{
    return library ? dlsym(library, name) : NULL;
}

EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }
EXPORT const char *fmi2GetVersion(void) { return "2.0"; }

EXPORT fmi2Component fmi2Instantiate(const char *instanceName, int fmuType, const char *guid,
                                     const char *resourceLocation,
                                     const fmi2CallbackFunctions *functions, int visible,
                                     int loggingOn)
{
    char error[8192] = "";
    if (load(resourceLocation, error, sizeof error) == NULL) {
        if (functions != NULL && functions->logger != NULL)
            functions->logger(functions->componentEnvironment, instanceName, fmi2Error,
                              "logStatusError", "%s", error);
        return NULL;
    }
    fmi2Component (*instantiate)(const char *, int, const char *, const char *,
                                 const fmi2CallbackFunctions *, int, int) =
        (fmi2Component (*)(const char *, int, const char *, const char *,
                           const fmi2CallbackFunctions *, int, int))function("fmi2Instantiate");
    if (instantiate == NULL) {
        if (functions != NULL && functions->logger != NULL)
            functions->logger(functions->componentEnvironment, instanceName, fmi2Error,
                              "logStatusError", "%s", "the export library has no fmi2Instantiate");
        return NULL;
    }
    return instantiate(instanceName, fmuType, guid, resourceLocation, functions, visible,
                       loggingOn);
}

/* Every other function is called on an instance, so the library is loaded: forward. */
#define FORWARD(name, params, args)                                                      \
    EXPORT fmi2Status name params                                                        \
    {                                                                                    \
        static fmi2Status (*target) params;                                             \
        if (target == NULL)                                                              \
            target = (fmi2Status (*) params)function(#name);                             \
        return target ? target args : fmi2Error;                                         \
    }

EXPORT void fmi2FreeInstance(fmi2Component c)
{
    void (*target)(fmi2Component) = (void (*)(fmi2Component))function("fmi2FreeInstance");
    if (target != NULL)
        target(c);
}

FORWARD(fmi2SetDebugLogging, (fmi2Component c, int on, size_t n, const char *const cat[]),
        (c, on, n, cat))
FORWARD(fmi2SetupExperiment, (fmi2Component c, int tolDef, double tol, double start,
                              int stopDef, double stop), (c, tolDef, tol, start, stopDef, stop))
FORWARD(fmi2EnterInitializationMode, (fmi2Component c), (c))
FORWARD(fmi2ExitInitializationMode, (fmi2Component c), (c))
FORWARD(fmi2Terminate, (fmi2Component c), (c))
FORWARD(fmi2Reset, (fmi2Component c), (c))
FORWARD(fmi2GetReal, (fmi2Component c, const fmi2ValueReference vr[], size_t n, double v[]),
        (c, vr, n, v))
FORWARD(fmi2GetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t n, int v[]),
        (c, vr, n, v))
FORWARD(fmi2GetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t n, int v[]),
        (c, vr, n, v))
FORWARD(fmi2GetString, (fmi2Component c, const fmi2ValueReference vr[], size_t n,
                        const char *v[]), (c, vr, n, v))
FORWARD(fmi2SetReal, (fmi2Component c, const fmi2ValueReference vr[], size_t n,
                      const double v[]), (c, vr, n, v))
FORWARD(fmi2SetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t n,
                         const int v[]), (c, vr, n, v))
FORWARD(fmi2SetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t n,
                         const int v[]), (c, vr, n, v))
FORWARD(fmi2SetString, (fmi2Component c, const fmi2ValueReference vr[], size_t n,
                        const char *const v[]), (c, vr, n, v))
FORWARD(fmi2GetFMUstate, (fmi2Component c, fmi2FMUstate *s), (c, s))
FORWARD(fmi2SetFMUstate, (fmi2Component c, fmi2FMUstate s), (c, s))
FORWARD(fmi2FreeFMUstate, (fmi2Component c, fmi2FMUstate *s), (c, s))
FORWARD(fmi2SerializedFMUstateSize, (fmi2Component c, fmi2FMUstate s, size_t *size),
        (c, s, size))
FORWARD(fmi2SerializeFMUstate, (fmi2Component c, fmi2FMUstate s, char data[], size_t size),
        (c, s, data, size))
FORWARD(fmi2DeSerializeFMUstate, (fmi2Component c, const char data[], size_t size,
                                  fmi2FMUstate *s), (c, data, size, s))
FORWARD(fmi2GetDirectionalDerivative, (fmi2Component c, const fmi2ValueReference u[],
                                       size_t nu, const fmi2ValueReference z[], size_t nz,
                                       const double dv[], double dz[]),
        (c, u, nu, z, nz, dv, dz))
FORWARD(fmi2SetRealInputDerivatives, (fmi2Component c, const fmi2ValueReference vr[],
                                      size_t n, const int order[], const double v[]),
        (c, vr, n, order, v))
FORWARD(fmi2GetRealOutputDerivatives, (fmi2Component c, const fmi2ValueReference vr[],
                                       size_t n, const int order[], double v[]),
        (c, vr, n, order, v))
FORWARD(fmi2DoStep, (fmi2Component c, double t, double h, int noSetPrior), (c, t, h, noSetPrior))
FORWARD(fmi2CancelStep, (fmi2Component c), (c))
FORWARD(fmi2GetStatus, (fmi2Component c, int kind, fmi2Status *v), (c, kind, v))
FORWARD(fmi2GetRealStatus, (fmi2Component c, int kind, double *v), (c, kind, v))
FORWARD(fmi2GetIntegerStatus, (fmi2Component c, int kind, int *v), (c, kind, v))
FORWARD(fmi2GetBooleanStatus, (fmi2Component c, int kind, int *v), (c, kind, v))
FORWARD(fmi2GetStringStatus, (fmi2Component c, int kind, const char **v), (c, kind, v))
