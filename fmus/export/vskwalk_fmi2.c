/*
 * The FMI 2.0 co-simulation export library of the vskwalk FMUs (Linux x86-64).
 *
 * It runs the FMU's Python slave (a fmus.base.ComponentSlave, itself a pythonfmu Fmi2Slave)
 * in the host's Python, in place of pythonfmu's own export library, for three reasons
 * (docs/fmus.md, "The export library"):
 *
 *  - speed: values are kept here, in C, between calls. fmi2Get* of fresh values and
 *    fmi2Set* never enter Python; values set are handed to Python with the next call that
 *    needs them (doStep, a get of stale outputs, a state, ...), and a step returns its
 *    outputs, so one communication step costs one Python call plus the snapshot;
 *  - failures: a Python exception becomes fmi2Error with its message logged, not fmi2Fatal;
 *  - exit: Python is initialised here when the host has none, and never finalised (a
 *    Py_FinalizeEx at unload, with numpy, scipy and numba loaded, crashes C hosts at exit).
 *
 * The Python side of the protocol is the ComponentSlave methods named _export_*; this file
 * knows nothing of the models. Written from the FMI 2.0.4 standard and CPython's limited C API
 * (the stable ABI, abi3), so one binary serves every CPython from 3.11 on.
 */
#define PY_SSIZE_T_CLEAN
#define Py_LIMITED_API 0x030B0000   /* the stable ABI of CPython >= 3.11: one binary for all */
#include <Python.h>

#include <ctype.h>
#include <limits.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "vskwalk_fmi2_uri.h"

/* ---- FMI 2.0 types (fmi2TypesPlatform.h, fmi2FunctionTypes.h) ------------------------- */
typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef void *fmi2FMUstate;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef char fmi2Char;
typedef const fmi2Char *fmi2String;
typedef char fmi2Byte;
#define fmi2True 1
#define fmi2False 0

typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef enum { fmi2ModelExchange, fmi2CoSimulation } fmi2Type;
typedef enum { fmi2DoStepStatus, fmi2PendingStatus, fmi2LastSuccessfulTime,
               fmi2Terminated } fmi2StatusKind;

typedef void (*fmi2CallbackLogger)(fmi2ComponentEnvironment, fmi2String, fmi2Status,
                                   fmi2String, fmi2String, ...);
typedef void *(*fmi2CallbackAllocateMemory)(size_t, size_t);
typedef void (*fmi2CallbackFreeMemory)(void *);
typedef void (*fmi2StepFinished)(fmi2ComponentEnvironment, fmi2Status);
typedef struct {
    const fmi2CallbackLogger logger;
    const fmi2CallbackAllocateMemory allocateMemory;
    const fmi2CallbackFreeMemory freeMemory;
    const fmi2StepFinished stepFinished;
    const fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

#define EXPORT __attribute__((visibility("default")))

/* ---- one instance ---------------------------------------------------------------------- */
enum { TYPE_REAL = 'r', TYPE_INTEGER = 'i', TYPE_BOOLEAN = 'b', TYPE_STRING = 's' };
enum { SETTABLE_NOT = 0, SETTABLE_INPUT = 1, SETTABLE_PARAMETER = 2 };

struct State;

typedef struct {
    char *name;
    fmi2CallbackLogger logger;
    fmi2ComponentEnvironment environment;
    int logging_on;
    PyObject *slave;
    PyObject *log_queue;        /* the slave's list of pythonfmu LogMsg */
    /* bound methods of the slave */
    PyObject *m_values, *m_step, *m_get_state, *m_set_state, *m_setup, *m_enter, *m_exit,
             *m_terminate, *m_reset, *m_set, *m_get_strings, *m_set_strings, *m_serialize,
             *m_deserialize;
    Py_ssize_t n;               /* number of variables; value reference = index */
    char *types;                /* TYPE_* per variable */
    char *settable;             /* SETTABLE_* per variable */
    Py_ssize_t n_outputs;
    Py_ssize_t *outputs;        /* indices of the outputs, in the order _export_* return them */
    double *reals;              /* the value of every Real variable (others unused) */
    int *ints;                  /* the value of every Integer and Boolean variable */
    int outputs_fresh;          /* the output values here are what Python would return now */
    Py_ssize_t n_pending;
    Py_ssize_t *pending;        /* variables set here and not yet handed to Python */
    char *is_pending;
    int terminated;             /* the model stopped (fmi2Terminated) */
    int initialized;            /* after fmi2ExitInitializationMode: parameters are fixed */
    int feedthrough;            /* once initialised: an input set can change an output */
    double time;                /* end of the last successful step */
    PyObject *strings;          /* keeps the last fmi2GetString results alive */
    struct State *deferred;     /* the state whose snapshot the next Python call takes */
    Py_ssize_t n_pending_before;   /* while deferred: the pending values set before it */
} Instance;

/* fmi2GetFMUstate copies the values here at once and defers the slave's snapshot to the
 * next call into Python (the snapshot is then the same: nothing in Python has changed in
 * between): fmi2DoStep takes it in the same call as the step, anything else first (see
 * take_deferred). A state whose snapshot failed has none: setting it is an error. */
typedef struct State {
    PyObject *state;            /* the slave's snapshot (NULL while deferred) */
    double *reals;
    int *ints;
    int outputs_fresh, terminated, initialized, feedthrough;
    double time;
} State;

/* *slot = value, releasing the object *slot held (GIL held). */
static void replace_reference(PyObject **slot, PyObject *value)
{
    PyObject *old = *slot;
    *slot = value;
    Py_XDECREF(old);
}

/* ---- logging ----------------------------------------------------------------------------- */
static void log_message(Instance *ins, fmi2Status status, const char *category, const char *text)
{
    if (ins->logger == NULL || (status == fmi2OK && !ins->logging_on))
        return;
    ins->logger(ins->environment, ins->name, status, category, "%s", text);
}

static void log_format(Instance *ins, fmi2Status status, const char *fmt, ...)
{
    char text[1024];
    va_list args;
    va_start(args, fmt);
    vsnprintf(text, sizeof text, fmt, args);
    va_end(args);
    log_message(ins, status, status >= fmi2Error ? "logStatusError" : "logAll", text);
}

/* Pass the messages the slave queued to the host's logger and empty the queue (GIL held). */
static void flush_log_queue(Instance *ins)
{
    Py_ssize_t count = PyList_Size(ins->log_queue);
    for (Py_ssize_t i = 0; i < count; i++) {
        PyObject *entry = PyList_GetItem(ins->log_queue, i);
        PyObject *status = PyObject_GetAttrString(entry, "status");
        PyObject *category = PyObject_GetAttrString(entry, "category");
        PyObject *message = PyObject_GetAttrString(entry, "msg");
        if (status && category && message) {
            long code = PyLong_AsLong(status);
            const char *cat = PyUnicode_Check(category) ? PyUnicode_AsUTF8AndSize(category, NULL) : "logAll";
            PyObject *text = PyObject_Str(message);
            if (text != NULL) {
                const char *utf8 = PyUnicode_AsUTF8AndSize(text, NULL);
                if (utf8 != NULL)
                    log_message(ins, (code >= 0 && code <= fmi2Fatal) ? (fmi2Status)code
                                                                     : fmi2Warning,
                                cat ? cat : "logAll", utf8);
                Py_DECREF(text);
            }
        }
        PyErr_Clear();
        Py_XDECREF(status);
        Py_XDECREF(category);
        Py_XDECREF(message);
    }
    if (count > 0)
        PyList_SetSlice(ins->log_queue, 0, count, NULL);
}

/* The pending Python exception as fmi2Error: its type and message go to the logger. */
static fmi2Status python_failure(Instance *ins, const char *function)
{
    PyObject *type, *value, *traceback;
    PyErr_Fetch(&type, &value, &traceback);
    PyErr_NormalizeException(&type, &value, &traceback);
    PyObject *name = type ? PyObject_GetAttrString(type, "__name__") : NULL;
    const char *type_name = name && PyUnicode_Check(name) ? PyUnicode_AsUTF8AndSize(name, NULL) : NULL;
    PyObject *text = value ? PyObject_Str(value) : NULL;
    const char *message = text ? PyUnicode_AsUTF8AndSize(text, NULL) : NULL;
    PyErr_Clear();
    if (ins->log_queue != NULL)
        flush_log_queue(ins);
    log_format(ins, fmi2Error, "%s failed: %s: %s", function, type_name ? type_name : "error",
               message ? message : "(no message)");
    Py_XDECREF(text);
    Py_XDECREF(name);
    Py_XDECREF(type);
    Py_XDECREF(value);
    Py_XDECREF(traceback);
    PyErr_Clear();
    return fmi2Error;
}

/* ---- values ---------------------------------------------------------------------------- */
/* Store one value the slave returned for variable i (GIL held); -1 on a wrong type. */
static int store_value(Instance *ins, Py_ssize_t i, PyObject *value)
{
    switch (ins->types[i]) {
    case TYPE_REAL: {
        double x = PyFloat_AsDouble(value);
        if (x == -1.0 && PyErr_Occurred())
            return -1;
        ins->reals[i] = x;
        return 0;
    }
    case TYPE_INTEGER: {
        long x = PyLong_AsLong(value);
        if (x == -1 && PyErr_Occurred())
            return -1;
        if (x < INT_MIN || x > INT_MAX) {
            PyErr_Format(PyExc_OverflowError, "Integer value %ld outside the 32 bits of "
                         "fmi2Integer", x);
            return -1;
        }
        ins->ints[i] = (int)x;
        return 0;
    }
    case TYPE_BOOLEAN: {
        int x = PyObject_IsTrue(value);
        if (x < 0)
            return -1;
        ins->ints[i] = x;
        return 0;
    }
    default:
        return 0;   /* strings live in Python */
    }
}

static int store_outputs(Instance *ins, PyObject *outputs)
{
    if (!PyTuple_Check(outputs) || PyTuple_Size(outputs) != ins->n_outputs) {
        PyErr_SetString(PyExc_TypeError, "the slave returned no tuple of every output");
        return -1;
    }
    for (Py_ssize_t k = 0; k < ins->n_outputs; k++)
        if (store_value(ins, ins->outputs[k], PyTuple_GetItem(outputs, k)) < 0)
            return -1;
    ins->outputs_fresh = 1;
    return 0;
}

static int store_all(Instance *ins, PyObject *values)
{
    if (!PyTuple_Check(values) || PyTuple_Size(values) != ins->n) {
        PyErr_SetString(PyExc_TypeError, "the slave returned no tuple of every value");
        return -1;
    }
    for (Py_ssize_t i = 0; i < ins->n; i++)
        if (store_value(ins, i, PyTuple_GetItem(values, i)) < 0)
            return -1;
    ins->outputs_fresh = 1;
    return 0;
}

static PyObject *python_value(Instance *ins, Py_ssize_t i)
{
    switch (ins->types[i]) {
    case TYPE_REAL:
        return PyFloat_FromDouble(ins->reals[i]);
    case TYPE_INTEGER:
        return PyLong_FromLong(ins->ints[i]);
    default:
        return PyBool_FromLong(ins->ints[i]);
    }
}

/* The pending values [first, end) as (indices, values), or None (GIL held). */
static PyObject *pending_tuple(Instance *ins, Py_ssize_t first, Py_ssize_t end)
{
    if (end == first)
        Py_RETURN_NONE;
    PyObject *indices = PyTuple_New(end - first);
    PyObject *values = PyTuple_New(end - first);
    if (indices == NULL || values == NULL) {
        Py_XDECREF(indices);
        Py_XDECREF(values);
        return NULL;
    }
    for (Py_ssize_t k = first; k < end; k++) {
        Py_ssize_t i = ins->pending[k];
        PyObject *index = PyLong_FromSsize_t(i), *value = python_value(ins, i);
        if (index == NULL || value == NULL) {
            Py_XDECREF(index);
            Py_XDECREF(value);
            Py_DECREF(indices);
            Py_DECREF(values);
            return NULL;      /* the values stay pending */
        }
        PyTuple_SetItem(indices, k - first, index);
        PyTuple_SetItem(values, k - first, value);
    }
    PyObject *pending = PyTuple_Pack(2, indices, values);
    Py_DECREF(indices);
    Py_DECREF(values);
    return pending;
}

static void clear_pending(Instance *ins)
{
    for (Py_ssize_t k = 0; k < ins->n_pending; k++)
        ins->is_pending[ins->pending[k]] = 0;
    ins->n_pending = 0;
}

/* The values set and not yet handed over, as (indices, values), or None (GIL held). The
 * pending list is emptied: the caller hands it to Python in its next call. */
static PyObject *take_pending(Instance *ins)
{
    PyObject *pending = pending_tuple(ins, 0, ins->n_pending);
    if (pending != NULL)
        clear_pending(ins);
    return pending;
}

static int take_deferred(Instance *ins);

/* The slave's queued log messages to the host, a pending exception kept (the queue is read
 * with none set; GIL held). */
static void flush_log_keeping_error(Instance *ins)
{
    PyObject *type, *value, *traceback;
    PyErr_Fetch(&type, &value, &traceback);
    flush_log_queue(ins);
    PyErr_Restore(type, value, traceback);
}

/* Call a slave method with the pending values first, then args (GIL held), after taking a
 * deferred snapshot. New reference. */
static PyObject *call_slave(Instance *ins, PyObject *method, PyObject *a, PyObject *b,
                            PyObject *c)
{
    if (take_deferred(ins) < 0)
        return NULL;
    PyObject *pending = take_pending(ins);
    if (pending == NULL)
        return NULL;
    /* a NULL a (or b, c) ends the argument list */
    PyObject *result = PyObject_CallFunctionObjArgs(method, pending, a, b, c, NULL);
    Py_DECREF(pending);
    flush_log_keeping_error(ins);
    return result;
}

/* Take the snapshot of the deferred state, if any (GIL held): the values set before the
 * state go to Python with it, as they would have at fmi2GetFMUstate. A snapshot that fails
 * is logged as that fmi2GetFMUstate's failure and leaves the state without one (setting it
 * is then refused), not the call that took it; -1 only if the values could not be built
 * (no memory), with a Python exception set. */
static int take_deferred(Instance *ins)
{
    struct State *state = ins->deferred;
    if (state == NULL)
        return 0;
    ins->deferred = NULL;
    /* only the values set before the state go with it; those set after stay pending */
    Py_ssize_t before = ins->n_pending_before;
    PyObject *pending = pending_tuple(ins, 0, before);
    if (pending == NULL)
        return -1;      /* the values stay pending */
    for (Py_ssize_t k = 0; k < before; k++)
        ins->is_pending[ins->pending[k]] = 0;
    memmove(ins->pending, ins->pending + before,
            (size_t)(ins->n_pending - before) * sizeof ins->pending[0]);
    ins->n_pending -= before;
    PyObject *snapshot = PyObject_CallFunctionObjArgs(ins->m_get_state, pending, NULL);
    Py_DECREF(pending);
    flush_log_keeping_error(ins);
    if (snapshot == NULL)     /* the state has none (setting it is refused); the call goes on */
        python_failure(ins, "fmi2GetFMUstate (its snapshot, taken at the next call)");
    else
        replace_reference(&state->state, snapshot);
    return 0;
}

/* take_deferred for a function called without the GIL. */
static fmi2Status settle_deferred(Instance *ins, const char *function)
{
    if (ins->deferred == NULL)
        return fmi2OK;
    PyGILState_STATE gil = PyGILState_Ensure();
    fmi2Status status = take_deferred(ins) < 0 ? python_failure(ins, function) : fmi2OK;
    PyGILState_Release(gil);
    return status;
}

/* Bring the outputs here up to date (GIL held); -1 with a Python exception set. */
static int refresh_outputs(Instance *ins)
{
    PyObject *outputs = call_slave(ins, ins->m_values, NULL, NULL, NULL);
    if (outputs == NULL)
        return -1;
    int ok = store_outputs(ins, outputs);
    Py_DECREF(outputs);
    return ok;
}

/* ---- the interpreter --------------------------------------------------------------------- */
static void start_python(void)
{
    if (Py_IsInitialized())
        return;
    /* a C host: initialise once, release the GIL, never finalise (see the header) */
    Py_InitializeEx(0);
    if (!Py_IsInitialized())
        return;
    PyObject *argv = Py_BuildValue("[s]", "vskwalk-fmu");
    if (argv != NULL) {
        PySys_SetObject("argv", argv);
        Py_DECREF(argv);
    }
    PyErr_Clear();
    PyEval_SaveThread();
}

static int ensure_python(void)
{
    static pthread_once_t once = PTHREAD_ONCE_INIT;   /* two instances on two threads */
    pthread_once(&once, start_python);
    return Py_IsInitialized() ? 0 : -1;
}

/* The slave class of the script named in resources/slavemodule.txt (GIL held). */
static PyObject *find_slave_class(Instance *ins, const char *resources)
{
    char file[4096];
    snprintf(file, sizeof file, "%s/slavemodule.txt", resources);
    FILE *f = fopen(file, "r");
    if (f == NULL) {
        log_format(ins, fmi2Error, "fmi2Instantiate: cannot read %s", file);
        return NULL;
    }
    char module_name[256] = {0};
    if (fgets(module_name, sizeof module_name, f) == NULL)
        module_name[0] = 0;
    fclose(f);
    module_name[strcspn(module_name, "\r\n \t")] = 0;

    PyObject *sys_path = PySys_GetObject("path");   /* borrowed */
    PyObject *folder = PyUnicode_FromString(resources);
    if (sys_path == NULL || folder == NULL) {
        Py_XDECREF(folder);
        return NULL;
    }
    int present = PySequence_Contains(sys_path, folder);
    if (present == 0 && PyList_Insert(sys_path, 0, folder) < 0)
        present = -1;
    Py_DECREF(folder);
    if (present < 0)
        return NULL;

    PyObject *module = PyImport_ImportModule(module_name);
    if (module == NULL)
        return NULL;
    PyObject *found = NULL, *key, *value;
    Py_ssize_t pos = 0;
    PyObject *dict = PyModule_GetDict(module);
    PyObject *module_str = PyUnicode_FromString(module_name);
    if (module_str == NULL) {
        Py_DECREF(module);
        return NULL;
    }
    while (found == NULL && PyDict_Next(dict, &pos, &key, &value)) {
        if (!PyType_Check(value) || !PyObject_HasAttrString(value, "_export_new"))
            continue;
        PyObject *owner = PyObject_GetAttrString(value, "__module__");
        if (owner != NULL && PyObject_RichCompareBool(owner, module_str, Py_EQ) == 1) {
            found = value;
            Py_INCREF(found);
        }
        Py_XDECREF(owner);
        PyErr_Clear();
    }
    Py_DECREF(module_str);
    Py_DECREF(module);
    if (found == NULL)
        PyErr_Format(PyExc_LookupError, "%s defines no vskwalk slave class", module_name);
    return found;
}

static int read_layout(Instance *ins)
{
    PyObject *layout = PyObject_CallMethod(ins->slave, "_export_layout", NULL);
    if (layout == NULL)
        return -1;
    const char *types, *settable;
    Py_ssize_t n_types, n_settable;
    PyObject *outputs, *values;
    if (!PyArg_ParseTuple(layout, "y#y#O!O!", &types, &n_types, &settable, &n_settable,
                          &PyTuple_Type, &outputs, &PyTuple_Type, &values)
        || n_types != n_settable) {
        if (!PyErr_Occurred())
            PyErr_SetString(PyExc_TypeError, "inconsistent _export_layout");
        Py_DECREF(layout);
        return -1;
    }
    ins->n = n_types;
    ins->types = malloc(n_types + 1);
    ins->settable = malloc(n_types + 1);
    ins->is_pending = calloc(n_types + 1, 1);
    ins->pending = calloc(n_types + 1, sizeof(Py_ssize_t));
    ins->reals = calloc(n_types + 1, sizeof(double));
    ins->ints = calloc(n_types + 1, sizeof(int));
    ins->n_outputs = PyTuple_Size(outputs);
    ins->outputs = calloc(ins->n_outputs + 1, sizeof(Py_ssize_t));
    if (!ins->types || !ins->settable || !ins->is_pending || !ins->pending || !ins->reals
        || !ins->ints || !ins->outputs) {
        Py_DECREF(layout);
        PyErr_NoMemory();
        return -1;
    }
    memcpy(ins->types, types, n_types);
    memcpy(ins->settable, settable, n_types);
    for (Py_ssize_t k = 0; k < ins->n_outputs; k++) {
        Py_ssize_t i = PyLong_AsSsize_t(PyTuple_GetItem(outputs, k));
        if (i < 0 || i >= ins->n) {
            Py_DECREF(layout);
            if (!PyErr_Occurred())
                PyErr_SetString(PyExc_IndexError, "output index out of range");
            return -1;
        }
        ins->outputs[k] = i;
    }
    int ok = store_all(ins, values);
    ins->outputs_fresh = 0;   /* start values: outputs are computed on first read */
    Py_DECREF(layout);
    return ok;
}

static PyObject *bind(Instance *ins, const char *name)
{
    return PyErr_Occurred() ? NULL : PyObject_GetAttrString(ins->slave, name);
}

static void free_instance(Instance *ins)
{
    if (ins == NULL)
        return;
    ins->deferred = NULL;   /* a state deferred until now keeps no snapshot */
    if (Py_IsInitialized()) {
        PyGILState_STATE gil = PyGILState_Ensure();
        PyObject **refs[] = {&ins->m_values, &ins->m_step, &ins->m_get_state, &ins->m_set_state,
                             &ins->m_setup, &ins->m_enter, &ins->m_exit, &ins->m_terminate,
                             &ins->m_reset, &ins->m_set, &ins->m_get_strings,
                             &ins->m_set_strings, &ins->m_serialize, &ins->m_deserialize,
                             &ins->log_queue, &ins->strings, &ins->slave};
        for (size_t k = 0; k < sizeof refs / sizeof refs[0]; k++)
            Py_CLEAR(*refs[k]);
        PyGILState_Release(gil);
    }
    free(ins->types);
    free(ins->settable);
    free(ins->is_pending);
    free(ins->pending);
    free(ins->reals);
    free(ins->ints);
    free(ins->outputs);
    free(ins->name);
    free(ins);
}

/* ---- FMI functions ----------------------------------------------------------------------- */
EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }
EXPORT const char *fmi2GetVersion(void) { return "2.0"; }

EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType,
                                     fmi2String fmuGUID, fmi2String fmuResourceLocation,
                                     const fmi2CallbackFunctions *functions,
                                     fmi2Boolean visible, fmi2Boolean loggingOn)
{
    Instance *ins = calloc(1, sizeof(Instance));
    if (ins == NULL)
        return NULL;
    ins->name = strdup(instanceName ? instanceName : "");
    if (functions != NULL) {
        ins->logger = functions->logger;
        ins->environment = functions->componentEnvironment;
    }
    ins->logging_on = loggingOn;
    if (fmuType != fmi2CoSimulation) {
        log_format(ins, fmi2Error, "fmi2Instantiate: this FMU is for co-simulation only");
        free_instance(ins);
        return NULL;
    }
    if (fmuResourceLocation == NULL) {
        log_format(ins, fmi2Error, "fmi2Instantiate: no fmuResourceLocation");
        free_instance(ins);
        return NULL;
    }
    if (ensure_python() < 0) {
        log_format(ins, fmi2Error, "fmi2Instantiate: the Python interpreter did not start");
        free_instance(ins);
        return NULL;
    }
    char *resources = path_from_uri(fmuResourceLocation);
    PyGILState_STATE gil = PyGILState_Ensure();
    int ok = 0;
    PyObject *cls = resources ? find_slave_class(ins, resources) : NULL;
    if (cls != NULL) {
        ins->slave = PyObject_CallMethod(cls, "_export_new", "sssii", ins->name, resources,
                                         fmuGUID ? fmuGUID : "", (int)visible, (int)loggingOn);
        Py_DECREF(cls);
    }
    if (ins->slave != NULL) {
        ins->log_queue = PyObject_GetAttrString(ins->slave, "log_queue");
        if (ins->log_queue != NULL && !PyList_Check(ins->log_queue))
            Py_CLEAR(ins->log_queue);
    }
    if (ins->log_queue != NULL && read_layout(ins) == 0) {
        ins->m_values = bind(ins, "_export_values");
        ins->m_step = bind(ins, "_export_step");
        ins->m_get_state = bind(ins, "_export_get_state");
        ins->m_set_state = bind(ins, "_export_set_state");
        ins->m_setup = bind(ins, "_export_setup");
        ins->m_enter = bind(ins, "_export_enter_initialization");
        ins->m_exit = bind(ins, "_export_exit_initialization");
        ins->m_terminate = bind(ins, "_export_terminate");
        ins->m_reset = bind(ins, "_export_reset");
        ins->m_set = bind(ins, "_export_set");
        ins->m_get_strings = bind(ins, "_export_get_strings");
        ins->m_set_strings = bind(ins, "_export_set_strings");
        ins->m_serialize = bind(ins, "_export_serialize");
        ins->m_deserialize = bind(ins, "_export_deserialize");
        ok = ins->m_values && ins->m_step && ins->m_get_state && ins->m_set_state
             && ins->m_setup && ins->m_enter && ins->m_exit && ins->m_terminate
             && ins->m_reset && ins->m_set && ins->m_get_strings && ins->m_set_strings
             && ins->m_serialize && ins->m_deserialize;
    }
    if (!ok) {
        if (PyErr_Occurred())
            python_failure(ins, "fmi2Instantiate");
        else
            log_format(ins, fmi2Error, "fmi2Instantiate failed");
    } else {
        flush_log_queue(ins);
    }
    PyGILState_Release(gil);
    free(resources);
    if (!ok) {
        free_instance(ins);
        return NULL;
    }
    return ins;
}

EXPORT void fmi2FreeInstance(fmi2Component c) { free_instance((Instance *)c); }

EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn,
                                      size_t nCategories, const fmi2String categories[])
{
    (void)nCategories;
    (void)categories;
    ((Instance *)c)->logging_on = loggingOn;
    return fmi2OK;
}

/* Call a slave method taking (pending[, a[, b]]) for its effect; its result is ignored. */
static fmi2Status simple_call(Instance *ins, PyObject *method, PyObject *a, PyObject *b,
                              const char *function)
{
    PyGILState_STATE gil = PyGILState_Ensure();
    PyObject *result = call_slave(ins, method, a, b, NULL);
    fmi2Status status = fmi2OK;
    if (result == NULL)
        status = python_failure(ins, function);
    Py_XDECREF(result);
    Py_XDECREF(a);
    Py_XDECREF(b);
    ins->outputs_fresh = 0;
    PyGILState_Release(gil);
    return status;
}

EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined,
                                      fmi2Real tolerance, fmi2Real startTime,
                                      fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    Instance *ins = (Instance *)c;
    ins->time = startTime;
    PyGILState_STATE gil = PyGILState_Ensure();
    PyObject *t = PyFloat_FromDouble(startTime);
    if (t == NULL) {
        fmi2Status status = python_failure(ins, "fmi2SetupExperiment");
        PyGILState_Release(gil);
        return status;
    }
    PyGILState_Release(gil);
    return simple_call(ins, ins->m_setup, t, NULL, "fmi2SetupExperiment");
}

EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    Instance *ins = (Instance *)c;
    return simple_call(ins, ins->m_enter, NULL, NULL, "fmi2EnterInitializationMode");
}

EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    Instance *ins = (Instance *)c;
    PyGILState_STATE gil = PyGILState_Ensure();
    /* (every value, whether an input can change an output of the model as built) */
    PyObject *result = call_slave(ins, ins->m_exit, NULL, NULL, NULL);
    fmi2Status status = fmi2OK;
    int feedthrough = -1;
    if (result != NULL && (!PyTuple_Check(result) || PyTuple_Size(result) != 2)) {
        PyErr_SetString(PyExc_TypeError,
                        "_export_exit_initialization returned no (values, feedthrough)");
    } else if (result != NULL && store_all(ins, PyTuple_GetItem(result, 0)) == 0) {
        feedthrough = PyObject_IsTrue(PyTuple_GetItem(result, 1));
    }
    if (feedthrough < 0) {
        status = python_failure(ins, "fmi2ExitInitializationMode");
        ins->outputs_fresh = 0;
    } else {
        ins->initialized = 1;
        ins->feedthrough = feedthrough;
    }
    Py_XDECREF(result);
    PyGILState_Release(gil);
    return status;
}

EXPORT fmi2Status fmi2Terminate(fmi2Component c)
{
    Instance *ins = (Instance *)c;
    return simple_call(ins, ins->m_terminate, NULL, NULL, "fmi2Terminate");
}

EXPORT fmi2Status fmi2Reset(fmi2Component c)
{
    Instance *ins = (Instance *)c;
    PyGILState_STATE gil = PyGILState_Ensure();
    int deferred_ok = take_deferred(ins);   /* a state taken before stays restorable */
    for (Py_ssize_t k = 0; k < ins->n_pending; k++)
        ins->is_pending[ins->pending[k]] = 0;
    ins->n_pending = 0;     /* values set before a reset are dropped with the instance */
    PyObject *values = deferred_ok < 0 ? NULL : call_slave(ins, ins->m_reset, NULL, NULL, NULL);
    fmi2Status status = fmi2OK;
    if (values == NULL || store_all(ins, values) < 0)
        status = python_failure(ins, "fmi2Reset");
    ins->outputs_fresh = 0;
    ins->terminated = 0;
    ins->initialized = 0;
    ins->time = 0.0;
    Py_XDECREF(values);
    PyGILState_Release(gil);
    return status;
}

/* ---- getting and setting values ---------------------------------------------------------- */
static const char *type_name(char type)
{
    switch (type) {
    case TYPE_REAL: return "Real";
    case TYPE_INTEGER: return "Integer";
    case TYPE_BOOLEAN: return "Boolean";
    default: return "String";
    }
}

/* fmi2Error unless every reference is a variable of `type`. */
static fmi2Status check_references(Instance *ins, const fmi2ValueReference vr[], size_t nvr,
                                   char type, const char *function)
{
    if (nvr > 0 && vr == NULL) {
        log_format(ins, fmi2Error, "%s: no value references", function);
        return fmi2Error;
    }
    for (size_t k = 0; k < nvr; k++) {
        if (vr[k] >= (fmi2ValueReference)ins->n) {
            log_format(ins, fmi2Error, "%s: value reference %u out of range [0, %zd]", function,
                       vr[k], ins->n - 1);
            return fmi2Error;
        }
        if (ins->types[vr[k]] != type) {
            log_format(ins, fmi2Error, "%s: value reference %u is a %s variable", function,
                       vr[k], type_name(ins->types[vr[k]]));
            return fmi2Error;
        }
    }
    return fmi2OK;
}

static fmi2Status ensure_fresh(Instance *ins, const char *function)
{
    if (ins->outputs_fresh)
        return fmi2OK;
    PyGILState_STATE gil = PyGILState_Ensure();
    fmi2Status status = refresh_outputs(ins) < 0 ? python_failure(ins, function) : fmi2OK;
    PyGILState_Release(gil);
    return status;
}

EXPORT fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                              fmi2Real value[])
{
    Instance *ins = (Instance *)c;
    fmi2Status status = check_references(ins, vr, nvr, TYPE_REAL, "fmi2GetReal");
    if (status == fmi2OK)
        status = ensure_fresh(ins, "fmi2GetReal");
    if (status != fmi2OK)
        return status;
    for (size_t k = 0; k < nvr; k++)
        value[k] = ins->reals[vr[k]];
    return fmi2OK;
}

static fmi2Status get_ints(Instance *ins, const fmi2ValueReference vr[], size_t nvr,
                           int value[], char type, const char *function)
{
    fmi2Status status = check_references(ins, vr, nvr, type, function);
    if (status == fmi2OK)
        status = ensure_fresh(ins, function);
    if (status != fmi2OK)
        return status;
    for (size_t k = 0; k < nvr; k++)
        value[k] = ins->ints[vr[k]];
    return fmi2OK;
}

EXPORT fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                 fmi2Integer value[])
{
    return get_ints((Instance *)c, vr, nvr, value, TYPE_INTEGER, "fmi2GetInteger");
}

EXPORT fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                 fmi2Boolean value[])
{
    return get_ints((Instance *)c, vr, nvr, value, TYPE_BOOLEAN, "fmi2GetBoolean");
}

/* A set the library does not take (an output, a parameter after initialisation) goes to
 * Python at once, so that the refusal and its message are the slave's. */
static fmi2Status refused_set(Instance *ins, fmi2ValueReference vr, PyObject *value,
                              const char *function)
{
    PyGILState_STATE gil = PyGILState_Ensure();
    PyObject *index = PyLong_FromUnsignedLong(vr);
    PyObject *result = index && value ? call_slave(ins, ins->m_set, index, value, NULL) : NULL;
    fmi2Status status = result == NULL ? python_failure(ins, function) : fmi2OK;
    Py_XDECREF(result);
    Py_XDECREF(index);
    Py_XDECREF(value);
    PyGILState_Release(gil);
    return status;
}

/* An input, or a parameter before fmi2ExitInitializationMode (fixed after it). */
static int may_set(Instance *ins, fmi2ValueReference vr)
{
    return ins->settable[vr] == SETTABLE_INPUT
           || (ins->settable[vr] == SETTABLE_PARAMETER && !ins->initialized);
}

/* A set while a state is deferred: new values go after the state's (fmi2DoStep hands them
 * to Python after taking its snapshot); a variable set again is the one case that needs
 * the snapshot first (its value at fmi2GetFMUstate is about to be overwritten here). */
static fmi2Status settle_deferred_for(Instance *ins, const fmi2ValueReference vr[],
                                      size_t nvr, const char *function)
{
    if (ins->deferred == NULL)
        return fmi2OK;
    for (size_t k = 0; k < nvr; k++)
        if (ins->is_pending[vr[k]])
            return settle_deferred(ins, function);
    return fmi2OK;
}

static void mark_pending(Instance *ins, Py_ssize_t i)
{
    if (!ins->is_pending[i]) {
        ins->is_pending[i] = 1;
        ins->pending[ins->n_pending++] = i;
    }
    if (ins->feedthrough || !ins->initialized)
        ins->outputs_fresh = 0;   /* else the outputs here stay what Python would return */
}

EXPORT fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                              const fmi2Real value[])
{
    Instance *ins = (Instance *)c;
    fmi2Status status = check_references(ins, vr, nvr, TYPE_REAL, "fmi2SetReal");
    if (status == fmi2OK)
        status = settle_deferred_for(ins, vr, nvr, "fmi2SetReal");
    if (status != fmi2OK)
        return status;
    for (size_t k = 0; k < nvr; k++) {
        if (!may_set(ins, vr[k])) {
            PyGILState_STATE gil = PyGILState_Ensure();
            PyObject *v = PyFloat_FromDouble(value[k]);
            PyGILState_Release(gil);
            return refused_set(ins, vr[k], v, "fmi2SetReal");
        }
    }
    for (size_t k = 0; k < nvr; k++) {
        ins->reals[vr[k]] = value[k];
        mark_pending(ins, vr[k]);
    }
    return fmi2OK;
}

static fmi2Status set_ints(Instance *ins, const fmi2ValueReference vr[], size_t nvr,
                           const int value[], char type, const char *function)
{
    fmi2Status status = check_references(ins, vr, nvr, type, function);
    if (status == fmi2OK)
        status = settle_deferred_for(ins, vr, nvr, function);
    if (status != fmi2OK)
        return status;
    for (size_t k = 0; k < nvr; k++) {
        if (!may_set(ins, vr[k])) {
            PyGILState_STATE gil = PyGILState_Ensure();
            PyObject *v = type == TYPE_BOOLEAN ? PyBool_FromLong(value[k])
                                               : PyLong_FromLong(value[k]);
            PyGILState_Release(gil);
            return refused_set(ins, vr[k], v, function);
        }
    }
    for (size_t k = 0; k < nvr; k++) {
        ins->ints[vr[k]] = type == TYPE_BOOLEAN ? (value[k] != fmi2False) : value[k];
        mark_pending(ins, vr[k]);
    }
    return fmi2OK;
}

EXPORT fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                 const fmi2Integer value[])
{
    return set_ints((Instance *)c, vr, nvr, value, TYPE_INTEGER, "fmi2SetInteger");
}

EXPORT fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                 const fmi2Boolean value[])
{
    return set_ints((Instance *)c, vr, nvr, value, TYPE_BOOLEAN, "fmi2SetBoolean");
}

static PyObject *reference_tuple(const fmi2ValueReference vr[], size_t nvr)
{
    PyObject *indices = PyTuple_New((Py_ssize_t)nvr);
    if (indices == NULL)
        return NULL;
    for (size_t k = 0; k < nvr; k++) {
        PyObject *index = PyLong_FromUnsignedLong(vr[k]);
        if (index == NULL) {
            Py_DECREF(indices);
            return NULL;
        }
        PyTuple_SetItem(indices, k, index);
    }
    return indices;
}

EXPORT fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                fmi2String value[])
{
    Instance *ins = (Instance *)c;
    fmi2Status status = check_references(ins, vr, nvr, TYPE_STRING, "fmi2GetString");
    if (status != fmi2OK)
        return status;
    PyGILState_STATE gil = PyGILState_Ensure();
    PyObject *indices = reference_tuple(vr, nvr);
    PyObject *strings = indices ? call_slave(ins, ins->m_get_strings, indices, NULL, NULL)
                                : NULL;
    Py_XDECREF(indices);
    if (strings != NULL && (!PyTuple_Check(strings) || PyTuple_Size(strings) != (Py_ssize_t)nvr)) {
        PyErr_SetString(PyExc_TypeError, "the slave returned no tuple of strings");
        Py_CLEAR(strings);
    }
    for (size_t k = 0; strings != NULL && k < nvr; k++) {
        value[k] = PyUnicode_AsUTF8AndSize(PyTuple_GetItem(strings, k), NULL);
        if (value[k] == NULL)
            Py_CLEAR(strings);
    }
    if (strings == NULL) {
        status = python_failure(ins, "fmi2GetString");
    } else {
        replace_reference(&ins->strings, strings);   /* the texts stay valid until the next call */
        ins->outputs_fresh = 0;   /* the pending values went to Python with the call */
    }
    PyGILState_Release(gil);
    return status;
}

EXPORT fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                const fmi2String value[])
{
    Instance *ins = (Instance *)c;
    fmi2Status status = check_references(ins, vr, nvr, TYPE_STRING, "fmi2SetString");
    if (status != fmi2OK)
        return status;
    PyGILState_STATE gil = PyGILState_Ensure();
    PyObject *indices = reference_tuple(vr, nvr);
    PyObject *texts = PyTuple_New((Py_ssize_t)nvr);
    for (size_t k = 0; texts != NULL && k < nvr; k++) {
        PyObject *text = PyUnicode_DecodeUTF8(value[k] ? value[k] : "",
                                              (Py_ssize_t)strlen(value[k] ? value[k] : ""),
                                              "replace");
        if (text == NULL)
            Py_CLEAR(texts);
        else
            PyTuple_SetItem(texts, k, text);
    }
    PyGILState_Release(gil);
    if (indices == NULL || texts == NULL) {
        gil = PyGILState_Ensure();
        Py_XDECREF(indices);
        Py_XDECREF(texts);
        status = python_failure(ins, "fmi2SetString");
        PyGILState_Release(gil);
        return status;
    }
    return simple_call(ins, ins->m_set_strings, indices, texts, "fmi2SetString");
}

/* ---- stepping ---------------------------------------------------------------------------- */
/* The snapshot _export_step took before stepping (its attribute _snapshot_before_step) into
 * the deferred state (GIL held; a pending exception is kept). */
static void adopt_step_snapshot(Instance *ins, struct State *state)
{
    PyObject *type, *value, *traceback;
    PyErr_Fetch(&type, &value, &traceback);
    PyObject *snapshot = PyObject_GetAttrString(ins->slave, "_snapshot_before_step");
    if (snapshot != NULL && snapshot != Py_None)
        replace_reference(&state->state, snapshot);
    else
        Py_XDECREF(snapshot);
    PyErr_Clear();
    if (PyObject_SetAttrString(ins->slave, "_snapshot_before_step", Py_None) < 0)
        PyErr_Clear();
    PyErr_Restore(type, value, traceback);
}

EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                             fmi2Real communicationStepSize,
                             fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    Instance *ins = (Instance *)c;
    if (ins->terminated) {
        log_format(ins, fmi2Error, "fmi2DoStep: the model stopped at t = %.17g s", ins->time);
        return fmi2Error;
    }
    PyGILState_STATE gil = PyGILState_Ensure();
    /* the deferred snapshot is taken in the step's call, between the values set before the
     * state and those set after it */
    struct State *deferred = ins->deferred;
    Py_ssize_t before = deferred != NULL ? ins->n_pending_before : ins->n_pending;
    PyObject *pending = pending_tuple(ins, 0, before);
    PyObject *later = pending ? pending_tuple(ins, before, ins->n_pending) : NULL;
    PyObject *t = PyFloat_FromDouble(currentCommunicationPoint);
    PyObject *h = PyFloat_FromDouble(communicationStepSize);
    PyObject *result = NULL;
    if (pending && later && t && h) {
        ins->deferred = NULL;
        clear_pending(ins);
        result = PyObject_CallFunctionObjArgs(ins->m_step, pending, t, h,
                                              deferred ? Py_True : Py_False, later, NULL);
        flush_log_keeping_error(ins);
    }
    Py_XDECREF(pending);
    Py_XDECREF(later);
    Py_XDECREF(t);
    Py_XDECREF(h);
    if (deferred != NULL && ins->deferred == NULL)   /* (the call was made) */
        adopt_step_snapshot(ins, deferred);
    fmi2Status status = fmi2OK;
    /* (running, outputs): running False is the model's own end (a fall): the step is done,
     * the outputs are its last values, and the FMU reports Terminated */
    if (result == NULL || !PyTuple_Check(result) || PyTuple_Size(result) != 2) {
        if (result != NULL && !PyErr_Occurred())
            PyErr_SetString(PyExc_TypeError, "_export_step returned no (running, outputs)");
        status = python_failure(ins, "fmi2DoStep");
        ins->outputs_fresh = 0;
    } else if (store_outputs(ins, PyTuple_GetItem(result, 1)) < 0) {
        status = python_failure(ins, "fmi2DoStep");
        ins->outputs_fresh = 0;
    } else {
        ins->time = currentCommunicationPoint + communicationStepSize;
        int running = PyObject_IsTrue(PyTuple_GetItem(result, 0));
        if (running < 0) {
            status = python_failure(ins, "fmi2DoStep");
        } else if (!running) {
            ins->terminated = 1;
            status = fmi2Discard;
        }
    }
    Py_XDECREF(result);
    PyGILState_Release(gil);
    return status;
}

EXPORT fmi2Status fmi2CancelStep(fmi2Component c)
{
    log_format((Instance *)c, fmi2Error, "fmi2CancelStep: doStep is never asynchronous here");
    return fmi2Error;
}

static fmi2Status status_not_available(fmi2Component c, const char *function,
                                       fmi2StatusKind s)
{
    log_format((Instance *)c, fmi2Discard, "%s: status kind %d is not available", function, s);
    return fmi2Discard;
}

EXPORT fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    (void)value;
    return status_not_available(c, "fmi2GetStatus", s);
}

EXPORT fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    if (s != fmi2LastSuccessfulTime)
        return status_not_available(c, "fmi2GetRealStatus", s);
    *value = ((Instance *)c)->time;
    return fmi2OK;
}

EXPORT fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s,
                                       fmi2Integer *value)
{
    (void)value;
    return status_not_available(c, "fmi2GetIntegerStatus", s);
}

EXPORT fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s,
                                       fmi2Boolean *value)
{
    if (s != fmi2Terminated)
        return status_not_available(c, "fmi2GetBooleanStatus", s);
    *value = ((Instance *)c)->terminated ? fmi2True : fmi2False;
    return fmi2OK;
}

EXPORT fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s,
                                      fmi2String *value)
{
    (void)value;
    return status_not_available(c, "fmi2GetStringStatus", s);
}

/* ---- FMU state --------------------------------------------------------------------------- */
static void free_state(State *state)
{
    if (state == NULL)
        return;
    free(state->reals);
    free(state->ints);
    free(state);
}

/* The library's values into a state (keep_values) and back (restore_values). */
static void keep_values(State *state, const Instance *ins)
{
    memcpy(state->reals, ins->reals, ins->n * sizeof(double));
    memcpy(state->ints, ins->ints, ins->n * sizeof(int));
    state->outputs_fresh = ins->outputs_fresh;
    state->terminated = ins->terminated;
    state->initialized = ins->initialized;
    state->feedthrough = ins->feedthrough;
    state->time = ins->time;
}

static void restore_values(Instance *ins, const State *state)
{
    memcpy(ins->reals, state->reals, ins->n * sizeof(double));
    memcpy(ins->ints, state->ints, ins->n * sizeof(int));
    ins->outputs_fresh = state->outputs_fresh;
    ins->terminated = state->terminated;
    ins->initialized = state->initialized;
    ins->feedthrough = state->feedthrough;
    ins->time = state->time;
}

EXPORT fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    Instance *ins = (Instance *)c;
    if (FMUstate == NULL) {
        log_format(ins, fmi2Error, "fmi2GetFMUstate: no place for the state (NULL)");
        return fmi2Error;
    }
    State *state = (State *)*FMUstate;
    if (state == NULL) {
        state = calloc(1, sizeof(State));
        if (state != NULL) {
            state->reals = malloc((ins->n + 1) * sizeof(double));
            state->ints = malloc((ins->n + 1) * sizeof(int));
        }
        if (state == NULL || state->reals == NULL || state->ints == NULL) {
            free_state(state);
            log_format(ins, fmi2Error, "fmi2GetFMUstate: out of memory");
            return fmi2Error;
        }
    }
    /* one deferred state at a time; a state given is overwritten; before initialisation
     * (rare, and a model may not have a state yet) the snapshot is taken at once */
    if ((ins->deferred != NULL && ins->deferred != state) || state->state != NULL
        || !ins->initialized) {
        PyGILState_STATE gil = PyGILState_Ensure();
        int failed = ins->deferred != state && take_deferred(ins) < 0;
        PyObject *snapshot = NULL;
        if (!failed && !ins->initialized) {
            snapshot = call_slave(ins, ins->m_get_state, NULL, NULL, NULL);
            failed = snapshot == NULL;
        }
        fmi2Status status = failed ? python_failure(ins, "fmi2GetFMUstate") : fmi2OK;
        if (!failed) {
            if (ins->deferred == state)
                ins->deferred = NULL;
            replace_reference(&state->state, snapshot);   /* NULL: deferred below */
        }
        PyGILState_Release(gil);
        if (failed) {
            if (*FMUstate == NULL)
                free_state(state);
            return status;
        }
    }
    if (state->state == NULL) {
        ins->deferred = state;
        ins->n_pending_before = ins->n_pending;
    }
    keep_values(state, ins);
    *FMUstate = state;
    return fmi2OK;
}

EXPORT fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    Instance *ins = (Instance *)c;
    State *state = (State *)FMUstate;
    if (settle_deferred(ins, "fmi2SetFMUstate") != fmi2OK)
        return fmi2Error;
    if (state == NULL || state->state == NULL) {
        log_format(ins, fmi2Error, "fmi2SetFMUstate: no FMU state");
        return fmi2Error;
    }
    PyGILState_STATE gil = PyGILState_Ensure();
    for (Py_ssize_t k = 0; k < ins->n_pending; k++)
        ins->is_pending[ins->pending[k]] = 0;
    ins->n_pending = 0;     /* values set since are overwritten by the state */
    PyObject *result = call_slave(ins, ins->m_set_state, state->state, NULL, NULL);
    fmi2Status status = fmi2OK;
    if (result == NULL) {
        status = python_failure(ins, "fmi2SetFMUstate");
        ins->outputs_fresh = 0;
    } else {
        restore_values(ins, state);
    }
    Py_XDECREF(result);
    PyGILState_Release(gil);
    return status;
}

EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    if (FMUstate == NULL || *FMUstate == NULL)
        return fmi2OK;
    State *state = (State *)*FMUstate;
    if (c != NULL && ((Instance *)c)->deferred == state)
        ((Instance *)c)->deferred = NULL;   /* its snapshot is never needed */
    if (Py_IsInitialized()) {
        PyGILState_STATE gil = PyGILState_Ensure();
        Py_CLEAR(state->state);
        PyGILState_Release(gil);
    }
    free_state(state);
    *FMUstate = NULL;
    return fmi2OK;
}

/* Serialized: [int64 n][int32 outputs_fresh, terminated, initialized, feedthrough][double time]
 * [n doubles][n int32][the slave's bytes]. */
static size_t header_size(Instance *ins)
{
    return sizeof(int64_t) + 4 * sizeof(int32_t) + sizeof(double)
           + ins->n * (sizeof(double) + sizeof(int32_t));
}

static PyObject *state_bytes(Instance *ins, State *state)
{
    PyObject *payload = PyObject_CallFunctionObjArgs(ins->m_serialize, state->state, NULL);
    if (payload != NULL && !PyBytes_Check(payload)) {
        PyErr_SetString(PyExc_TypeError, "_export_serialize returned no bytes");
        Py_CLEAR(payload);
    }
    return payload;
}

EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate,
                                             size_t *size)
{
    Instance *ins = (Instance *)c;
    State *state = (State *)FMUstate;
    if (state != NULL && state == ins->deferred && settle_deferred(ins, "fmi2SerializedFMUstateSize") != fmi2OK)
        return fmi2Error;
    if (state == NULL || state->state == NULL) {
        log_format(ins, fmi2Error, "fmi2SerializedFMUstateSize: no FMU state");
        return fmi2Error;
    }
    PyGILState_STATE gil = PyGILState_Ensure();
    PyObject *payload = state_bytes(ins, state);
    fmi2Status status = fmi2OK;
    if (payload == NULL)
        status = python_failure(ins, "fmi2SerializedFMUstateSize");
    else
        *size = header_size(ins) + (size_t)PyBytes_Size(payload);
    Py_XDECREF(payload);
    PyGILState_Release(gil);
    return status;
}

EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate,
                                        fmi2Byte serializedState[], size_t size)
{
    Instance *ins = (Instance *)c;
    State *state = (State *)FMUstate;
    if (state != NULL && state == ins->deferred && settle_deferred(ins, "fmi2SerializeFMUstate") != fmi2OK)
        return fmi2Error;
    if (state == NULL || state->state == NULL) {
        log_format(ins, fmi2Error, "fmi2SerializeFMUstate: no FMU state");
        return fmi2Error;
    }
    PyGILState_STATE gil = PyGILState_Ensure();
    PyObject *payload = state_bytes(ins, state);
    fmi2Status status = fmi2OK;
    if (payload == NULL) {
        status = python_failure(ins, "fmi2SerializeFMUstate");
    } else if (size < header_size(ins) + (size_t)PyBytes_Size(payload)) {
        log_format(ins, fmi2Error, "fmi2SerializeFMUstate: %zu bytes given, %zu needed", size,
                   header_size(ins) + (size_t)PyBytes_Size(payload));
        status = fmi2Error;
    } else {
        char *p = serializedState;
        int64_t n = ins->n;
        int32_t flags[4] = {state->outputs_fresh, state->terminated, state->initialized,
                            state->feedthrough};
        memcpy(p, &n, sizeof n); p += sizeof n;
        memcpy(p, flags, sizeof flags); p += sizeof flags;
        memcpy(p, &state->time, sizeof(double)); p += sizeof(double);
        memcpy(p, state->reals, ins->n * sizeof(double)); p += ins->n * sizeof(double);
        for (Py_ssize_t i = 0; i < ins->n; i++) {
            int32_t v = state->ints[i];
            memcpy(p, &v, sizeof v);
            p += sizeof v;
        }
        memcpy(p, PyBytes_AsString(payload), (size_t)PyBytes_Size(payload));
    }
    Py_XDECREF(payload);
    PyGILState_Release(gil);
    return status;
}

EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[],
                                          size_t size, fmi2FMUstate *FMUstate)
{
    Instance *ins = (Instance *)c;
    int64_t n = -1;
    if (FMUstate == NULL) {
        log_format(ins, fmi2Error, "fmi2DeSerializeFMUstate: no place for the state (NULL)");
        return fmi2Error;
    }
    if (serializedState == NULL || size < header_size(ins)
        || (memcpy(&n, serializedState, sizeof n), n != ins->n)) {
        log_format(ins, fmi2Error, "fmi2DeSerializeFMUstate: not a state of this FMU");
        return fmi2Error;
    }
    State *state = calloc(1, sizeof(State));
    if (state != NULL) {
        state->reals = malloc((ins->n + 1) * sizeof(double));
        state->ints = malloc((ins->n + 1) * sizeof(int));
    }
    if (state == NULL || state->reals == NULL || state->ints == NULL) {
        free_state(state);
        log_format(ins, fmi2Error, "fmi2DeSerializeFMUstate: out of memory");
        return fmi2Error;
    }
    const char *p = serializedState + sizeof n;
    int32_t flags[4];
    memcpy(flags, p, sizeof flags); p += sizeof flags;
    memcpy(&state->time, p, sizeof(double)); p += sizeof(double);
    memcpy(state->reals, p, ins->n * sizeof(double)); p += ins->n * sizeof(double);
    for (Py_ssize_t i = 0; i < ins->n; i++) {
        int32_t v;
        memcpy(&v, p, sizeof v);
        p += sizeof v;
        state->ints[i] = v;
    }
    state->outputs_fresh = flags[0];
    state->terminated = flags[1];
    state->initialized = flags[2];
    state->feedthrough = flags[3];
    PyGILState_STATE gil = PyGILState_Ensure();
    PyObject *payload = PyBytes_FromStringAndSize(p, (Py_ssize_t)(size - header_size(ins)));
    state->state = payload ? PyObject_CallFunctionObjArgs(ins->m_deserialize, payload, NULL) : NULL;
    Py_XDECREF(payload);
    fmi2Status status = fmi2OK;
    if (state->state == NULL) {
        status = python_failure(ins, "fmi2DeSerializeFMUstate");
        free_state(state);
    } else if (*FMUstate != NULL) {      /* a state given: overwritten in place */
        State *old = (State *)*FMUstate;
        if (ins->deferred == old)
            ins->deferred = NULL;
        State swapped = *old;           /* the new contents into the given state */
        *old = *state;
        *state = swapped;
        Py_CLEAR(state->state);         /* and the old ones freed */
        free_state(state);
    } else {
        *FMUstate = state;
    }
    PyGILState_Release(gil);
    return status;
}

/* ---- not provided (canInterpolateInputs, providesDirectionalDerivative... are false) --- */
EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[],
                                               size_t nu, const fmi2ValueReference z[],
                                               size_t nz, const fmi2Real dv[], fmi2Real dz[])
{
    (void)u; (void)nu; (void)z; (void)nz; (void)dv; (void)dz;
    log_format((Instance *)c, fmi2Error, "fmi2GetDirectionalDerivative is not provided");
    return fmi2Error;
}

EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                              size_t nvr, const fmi2Integer order[],
                                              const fmi2Real value[])
{
    (void)vr; (void)nvr; (void)order; (void)value;
    log_format((Instance *)c, fmi2Error, "fmi2SetRealInputDerivatives is not provided");
    return fmi2Error;
}

EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                               size_t nvr, const fmi2Integer order[],
                                               fmi2Real value[])
{
    (void)vr; (void)nvr; (void)order; (void)value;
    log_format((Instance *)c, fmi2Error, "fmi2GetRealOutputDerivatives is not provided");
    return fmi2Error;
}
