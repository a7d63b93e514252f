/* The Python slave behind an FMU instance: creating it, calling it, its log queue, and the
 * fast step path (inputs and outputs kept in C buffers, one Python call per step). */
#define _GNU_SOURCE
#include "slave.h"

#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "thread_state.h"

#define TEXT_SIZE 4096

void slave_log(Slave *slave, int status, const char *format, ...) {
    if (!slave->log || (status == SLAVE_OK && !slave->logging_on)) return;
    char text[TEXT_SIZE];
    va_list args;
    va_start(args, format);
    vsnprintf(text, sizeof text, format, args);
    va_end(args);
    static const char *const categories[] = {"logAll", "logStatusWarning", "logStatusDiscard", "logStatusError",
                                             "logStatusFatal"};
    slave->log(slave->log_context, status, categories[status >= 0 && status <= 4 ? status : 0], text);
}

/* The pending Python exception, logged as Error for `function` (after the slave's own
 * queued messages, which it logged before raising). GIL held. */
void slave_report_exception(Slave *slave, const char *function) {
    char text[TEXT_SIZE];
    python_exception_text(text, sizeof text);
    slave_drain_logs(slave);
    char hint[1024] = "";
    if (strncmp(text, "ModuleNotFoundError", 19) == 0) python_missing_module_hint(text, hint, sizeof hint);
    slave_log(slave, SLAVE_ERROR, "%s: %s%s", function, text, hint);
}

void slave_drain_logs(Slave *slave) {
    if (!slave->log_queue) return;
    Py_ssize_t n = py.PyList_Size(slave->log_queue);
    if (n <= 0) {
        if (n < 0) py.PyErr_Clear();
        return;
    }
    /* take the messages out first: formatting them runs Python code, which may log again */
    PyObject *messages = py.PySequence_Tuple(slave->log_queue);
    if (!messages || py.PyList_SetSlice(slave->log_queue, 0, n, NULL) != 0) {
        python_release(messages);
        py.PyErr_Clear();
        return;
    }
    for (Py_ssize_t i = 0; i < n; i++) {
        PyObject *message = py.PyTuple_GetItem(messages, i); /* borrowed */
        PyObject *status = py.PyObject_GetAttrString(message, "status");
        PyObject *category = py.PyObject_GetAttrString(message, "category");
        PyObject *text = py.PyObject_GetAttrString(message, "msg");
        PyObject *category_text = category && category != py.none ? py.PyObject_Str(category) : NULL;
        PyObject *text_text = text ? py.PyObject_Str(text) : NULL;
        long level = status ? py.PyLong_AsLong(status) : 0;
        py.PyErr_Clear();
        if (level < 0 || level > 4) level = SLAVE_ERROR;
        if (slave->log && (level > SLAVE_OK || slave->logging_on)) {
            slave->log(slave->log_context, (int)level, python_utf8(category_text), python_utf8(text_text));
        }
        python_release(status);
        python_release(category);
        python_release(text);
        python_release(category_text);
        python_release(text_text);
    }
    python_release(messages);
}

PyObject *slave_call(Slave *slave, const char *function, const char *method, PyObject *args) {
    if (!slave->slave) {
        python_release(args);
        slave_log(slave, SLAVE_ERROR, "%s: this instance has no Python slave (an earlier reset failed); free it",
                  function);
        return NULL;
    }
    PyObject *callable = py.PyObject_GetAttrString(slave->slave, method);
    PyObject *result = callable ? py.PyObject_CallObject(callable, args) : NULL;
    python_release(callable);
    python_release(args);
    if (!result) {
        slave_report_exception(slave, function);
        return NULL;
    }
    slave_drain_logs(slave);
    return result;
}

/* Enter Python: 0 and the GIL taken, or -1 (logged) when no interpreter runs any more. */
int slave_enter(Slave *slave, const char *function, PyGILStateToken *gil) {
    if (!py.Py_IsInitialized || !py.Py_IsInitialized()) {
        slave_log(slave, SLAVE_ERROR, "%s: the Python interpreter is not running", function);
        return -1;
    }
    *gil = thread_state_enter();
    return 0;
}

void slave_leave(PyGILStateToken gil) { thread_state_leave(gil); }

int slave_call_simple(Slave *slave, const char *function, const char *method, PyObject *args) {
    PyGILStateToken gil;
    if (slave_enter(slave, function, &gil) != 0) return SLAVE_ERROR;
    PyObject *result = slave_call(slave, function, method, args);
    python_release(result);
    slave_leave(gil);
    return result ? SLAVE_OK : SLAVE_ERROR;
}

PyObject *slave_vr_list(const uint32_t *vrs, size_t n) {
    PyObject *list = py.PyList_New((Py_ssize_t)n);
    for (size_t i = 0; list && i < n; i++) py.PyList_SetItem(list, (Py_ssize_t)i, py.PyLong_FromUnsignedLong(vrs[i]));
    return list;
}

/* The slave class: the non-abstract subclass of `base` found in the module with the longest
 * MRO (pythonfmu's builder picks the model class by the same rule). New reference or NULL. */
static PyObject *find_slave_class(Slave *slave, PyObject *module, PyObject *base, const char *module_name) {
    PyObject *values = py.PyDict_Values(py.PyModule_GetDict(module));
    if (!values) return NULL;
    PyObject *best = NULL;
    Py_ssize_t best_depth = -1;
    int ambiguous = 0;
    for (Py_ssize_t i = 0; i < py.PyList_Size(values); i++) {
        PyObject *candidate = py.PyList_GetItem(values, i);
        int is_slave = py.PyObject_IsSubclass(candidate, base);
        if (is_slave != 1) { /* -1: not a class at all */
            py.PyErr_Clear();
            continue;
        }
        PyObject *abstract = py.PyObject_GetAttrString(candidate, "__abstractmethods__");
        int is_abstract = abstract ? py.PyObject_IsTrue(abstract) == 1 : 0;
        python_release(abstract);
        py.PyErr_Clear();
        if (is_abstract) continue;
        PyObject *mro = py.PyObject_GetAttrString(candidate, "__mro__");
        Py_ssize_t depth = mro ? py.PyTuple_Size(mro) : 0;
        python_release(mro);
        py.PyErr_Clear();
        if (depth > best_depth) {
            python_release(best);
            py.Py_IncRef(candidate);
            best = candidate;
            best_depth = depth;
            ambiguous = 0;
        } else if (depth == best_depth && candidate != best) {
            ambiguous = 1;
        }
    }
    python_release(values);
    if (!best || ambiguous) {
        slave_log(slave, SLAVE_ERROR, "module %s has %s slave class (a non-abstract subclass of %s with the "
                  "longest MRO)", module_name, best ? "more than one" : "no", "the pythonfmu slave base class");
        python_release(best);
        return NULL;
    }
    return best;
}

static int read_module_name(Slave *slave, const char *resources, char *name, size_t name_size) {
    char path[4200];
    snprintf(path, sizeof path, "%s/slavemodule.txt", resources);
    FILE *file = fopen(path, "r");
    if (!file) {
        slave_log(slave, SLAVE_ERROR, "cannot read %s: is this a pythonfmu FMU?", path);
        return -1;
    }
    char *line = fgets(name, (int)name_size, file);
    fclose(file);
    size_t n = line ? strlen(name) : 0;
    while (n && (name[n - 1] == '\n' || name[n - 1] == '\r' || name[n - 1] == ' ')) name[--n] = '\0';
    if (!n) {
        slave_log(slave, SLAVE_ERROR, "%s is empty: it must name the slave module", path);
        return -1;
    }
    return 0;
}

int slave_check_token(Slave *slave, const char *function, const char *resources, const char *attribute,
                      const char *token) {
    char path[4200];
    snprintf(path, sizeof path, "%s/../modelDescription.xml", resources);
    FILE *file = fopen(path, "rb");
    if (!file) return 0; /* an importer that unpacked only the resources */
    char head[16384];
    size_t n = fread(head, 1, sizeof head - 1, file);
    fclose(file);
    head[n] = '\0';
    char pattern[64];
    snprintf(pattern, sizeof pattern, " %s=\"", attribute);
    const char *found = strstr(head, pattern);
    if (!found) return 0;
    found += strlen(pattern);
    const char *end = strchr(found, '"');
    size_t length = end ? (size_t)(end - found) : 0;
    if (token && end && strlen(token) == length && strncmp(found, token, length) == 0) return 0;
    slave_log(slave, SLAVE_ERROR, "%s: %s %s does not match this FMU's modelDescription.xml (%.*s)", function,
              attribute, token ? token : "(none)", (int)length, found);
    return -1;
}

static int instantiate(Slave *slave, const char *function) {
    PyObject *args = py.PyTuple_New(0);
    PyObject *object = args ? py.PyObject_Call(slave->slave_class, args, slave->kwargs) : NULL;
    python_release(args);
    if (!object) {
        slave_report_exception(slave, function);
        return -1;
    }
    PyObject *queue = slave_call(&(Slave){.slave = object, .log = slave->log, .log_context = slave->log_context},
                                 function, "_get_log_queue", NULL);
    if (!queue || py.PyList_Size(queue) < 0) {
        py.PyErr_Clear();
        slave_log(slave, SLAVE_ERROR, "%s: the slave's _get_log_queue() did not return a list", function);
        python_release(queue);
        python_release(object);
        return -1;
    }
    slave->slave = object;
    slave->log_queue = queue;
    slave_drain_logs(slave);
    return 0;
}

int slave_create(Slave *slave, const char *function, const char *resources, const char *instance_name,
                 int visible, const char *base_module, const char *base_class) {
    char module_name[256];
    if (read_module_name(slave, resources, module_name, sizeof module_name) != 0) return -1;
    PyGILStateToken gil;
    if (slave_enter(slave, function, &gil) != 0) return -1;
    int status = -1;
    PyObject *path = py.PySys_GetObject("path"); /* borrowed */
    PyObject *folder = py.PyUnicode_DecodeFSDefault(resources);
    PyObject *module = NULL, *base_owner = NULL, *base = NULL, *bytecode = NULL;
    if (!path || !folder) goto python_error;
    /* first on sys.path, even if an earlier instance (or anything else) put it further back */
    int present;
    while ((present = py.PySequence_Contains(path, folder)) == 1) {
        Py_ssize_t where = py.PySequence_Index(path, folder);
        if (where < 0 || py.PySequence_DelItem(path, where) != 0) goto python_error;
    }
    if (present < 0 || py.PyList_Insert(path, 0, folder) != 0) goto python_error;
    bytecode = python_bytecode_off(); /* the FMU's modules are compiled in memory only */
    module = py.PyImport_ImportModule(module_name);
    if (!module) goto python_error;
    base_owner = py.PyImport_ImportModule(base_module);
    base = base_owner ? py.PyObject_GetAttrString(base_owner, base_class) : NULL;
    if (!base) goto python_error;
    slave->slave_class = find_slave_class(slave, module, base, module_name);
    if (!slave->slave_class) goto done;
    slave->kwargs = py.PyDict_New();
    PyObject *name = py.PyUnicode_FromString(instance_name);
    PyObject *shown = py.PyBool_FromLong(visible);
    int filled = slave->kwargs && name && shown && py.PyDict_SetItemString(slave->kwargs, "instance_name", name) == 0 &&
                 py.PyDict_SetItemString(slave->kwargs, "resources", folder) == 0 &&
                 py.PyDict_SetItemString(slave->kwargs, "visible", shown) == 0;
    python_release(name);
    python_release(shown);
    if (!filled) goto python_error;
    status = instantiate(slave, function);
    if (status == 0) {
        slave->counted = 1;
        thread_state_instance_opened();
    }
    goto done;
python_error:
    slave_report_exception(slave, function);
done:
    python_bytecode_restore(bytecode);
    python_release(folder);
    python_release(module);
    python_release(base_owner);
    python_release(base);
    slave_leave(gil);
    return status;
}

int slave_recreate(Slave *slave, const char *function) {
    PyGILStateToken gil;
    if (slave_enter(slave, function, &gil) != 0) return SLAVE_ERROR;
    slave_drop_binding(slave, 1);
    slave_drain_logs(slave);
    python_release(slave->log_queue);
    python_release(slave->slave);
    slave->log_queue = NULL;
    slave->slave = NULL;
    int status = instantiate(slave, function) == 0 ? SLAVE_OK : SLAVE_ERROR;
    slave_leave(gil);
    return status;
}

void slave_destroy(Slave *slave) {
    if (py.Py_IsInitialized && py.Py_IsInitialized()) {
        PyGILStateToken gil = thread_state_enter();
        slave_drop_binding(slave, 1);
        slave_drain_logs(slave);
        python_release(slave->log_queue);
        python_release(slave->slave);
        python_release(slave->slave_class);
        python_release(slave->kwargs);
        if (python_started_here()) {
            /* No finalisation will flush what the slave printed: do it now. */
            static const char *const streams[] = {"stdout", "stderr"};
            for (int i = 0; i < 2; i++) {
                PyObject *stream = py.PySys_GetObject(streams[i]);
                PyObject *flush = stream ? py.PyObject_GetAttrString(stream, "flush") : NULL;
                python_release(flush ? py.PyObject_CallObject(flush, NULL) : NULL);
                python_release(flush);
                py.PyErr_Clear();
            }
        }
        slave_leave(gil);
    } else {
        /* The interpreter is gone (freed after the host's Python finalised): its objects
         * went with it; only the C memory is ours to free. */
        slave_drop_binding(slave, 0);
    }
    slave->log_queue = slave->slave = slave->slave_class = slave->kwargs = NULL;
    if (slave->counted) thread_state_instance_closed(); /* after the GIL is given back */
    slave->counted = 0;
}
