/* Finding, loading and starting the Python interpreter; the function table; exception text.
 *
 * Process-wide state is a handful of plain variables: nothing here has a destructor, no
 * atexit handler is registered and the interpreter is never finalised, so the host's exit()
 * (or a dlclose of this library) never runs Python code or touches Python memory. */
#define _GNU_SOURCE
#include "python_api.h"

#include <dlfcn.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "python_discovery.h"

PythonApi py;

/* Lets tools tell this runtime from pythonfmu's binary by its bytes (see
 * fascdf.tools.build.runtime.RUNTIME_MARKER). */
__attribute__((used)) static const char runtime_marker[] = "fascdf-pythonfmu-runtime/1";

static pthread_mutex_t attach_lock = PTHREAD_MUTEX_INITIALIZER;
static int attached;
static int started_here;

int python_started_here(void) { return started_here; }

void python_release(PyObject *object) {
    if (object) py.Py_DecRef(object);
}

/* BLAS thread pools inside an FMU: one thread (a 200 x 200 solve took 62 s instead of 1 s
 * with the default pool on a 2-core machine). Must happen before numpy is imported; a value
 * the user set is kept. */
static void limit_blas_threads(void) {
    static const char *const names[] = {"OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"};
    for (size_t i = 0; i < sizeof names / sizeof names[0]; i++) {
        if (!getenv(names[i])) setenv(names[i], "1", 0);
    }
}

static int resolve(void *handle, const char *library, char *reason, size_t reason_size) {
#define FASCDF_PYTHON_RESOLVE(ret, name, params)                                               \
    *(void **)(&py.name) = dlsym(handle, #name);                                             \
    if (!py.name) {                                                                          \
        snprintf(reason, reason_size, "%s has no symbol %s (is it a CPython 3.8+ libpython?)", \
                 library, #name);                                                            \
        return -1;                                                                           \
    }
    FASCDF_PYTHON_FUNCTIONS(FASCDF_PYTHON_RESOLVE)
#undef FASCDF_PYTHON_RESOLVE
    *(void **)(&py.Py_SetPythonHome) = dlsym(handle, "Py_SetPythonHome");
    *(void **)(&py.Py_SetProgramName) = dlsym(handle, "Py_SetProgramName");
    *(void **)(&py.PyGILState_Check) = dlsym(handle, "PyGILState_Check");
    py.none = (PyObject *)dlsym(handle, "_Py_NoneStruct");
    py.true_ = (PyObject *)dlsym(handle, "_Py_TrueStruct");
    py.false_ = (PyObject *)dlsym(handle, "_Py_FalseStruct");
    if (!py.none || !py.true_ || !py.false_) {
        snprintf(reason, reason_size, "%s has no symbol _Py_NoneStruct, _Py_TrueStruct or _Py_FalseStruct", library);
        return -1;
    }
    return 0;
}

static int is_directory(const char *path) {
    struct stat info;
    return stat(path, &info) == 0 && S_ISDIR(info.st_mode);
}

/* The installation prefix of a libpython: the nearest of its parent folders that holds
 * lib/pythonX.Y/encodings (the first module Python imports; without it Py_InitializeEx
 * aborts the process instead of returning an error). */
static int find_prefix(const char *library, const char *version, char *prefix, size_t prefix_size) {
    char folder[4096];
    snprintf(folder, sizeof folder, "%.4000s", library);
    for (int level = 0; level < 4; level++) {
        char *slash = strrchr(folder, '/');
        if (!slash) return -1;
        *slash = '\0';
        char probe[4200];
        snprintf(probe, sizeof probe, "%s/lib/python%s/encodings", folder[0] ? folder : "", version);
        if (is_directory(probe)) {
            snprintf(prefix, prefix_size, "%s", folder[0] ? folder : "/");
            return 0;
        }
    }
    return -1;
}

/* "3.11" from Py_GetVersion()'s "3.11.7 (main, ...)". */
static void major_minor(char *version, size_t version_size) {
    const char *full = py.Py_GetVersion();
    size_t n = 0;
    int dots = 0;
    while (full[n] && n + 1 < version_size) {
        if (full[n] == '.' && ++dots == 2) break;
        if (full[n] != '.' && (full[n] < '0' || full[n] > '9')) break;
        n++;
    }
    memcpy(version, full, n);
    version[n] = '\0';
}

/* With the GIL held: site.addsitedir() for each folder of a ':'-separated list not yet on
 * sys.path, so .pth files are honoured as in the environment itself. */
static int add_site_folders(const char *list, char *reason, size_t reason_size) {
    if (!list || !list[0]) return 0;
    PyObject *site = py.PyImport_ImportModule("site");
    PyObject *add = site ? py.PyObject_GetAttrString(site, "addsitedir") : NULL;
    python_release(site);
    if (!add) {
        python_exception_text(reason, reason_size);
        return -1;
    }
    char *copy = strdup(list);
    int status = copy ? 0 : -1;
    for (char *cursor = copy, *folder; status == 0 && (folder = strsep(&cursor, ":")) != NULL;) {
        if (!folder[0]) continue;
        PyObject *path = py.PySys_GetObject("path"); /* borrowed */
        PyObject *name = py.PyUnicode_DecodeFSDefault(folder);
        int present = path && name ? py.PySequence_Contains(path, name) : -1;
        PyObject *done = NULL;
        if (present == 0) {
            PyObject *args = py.PyTuple_New(1);
            py.Py_IncRef(name);
            py.PyTuple_SetItem(args, 0, name);
            done = py.PyObject_CallObject(add, args);
            python_release(args);
        }
        python_release(name);
        if (present != 1 && !done) {
            char text[400];
            python_exception_text(text, sizeof text);
            snprintf(reason, reason_size, "site.addsitedir(%s) failed: %s", folder, text);
            status = -1;
        }
        python_release(done);
    }
    free(copy);
    python_release(add);
    return status;
}

/* Python keeps the pointers given to Py_SetProgramName / Py_SetPythonHome: the decoded
 * strings are allocated once and never freed. */
static void set_location(void (*setter)(const wchar_t *), const char *value) {
    wchar_t *decoded = setter ? py.Py_DecodeLocale(value, NULL) : NULL;
    if (decoded) setter(decoded);
}

/* Where the running interpreter came from, kept on sys (every copy of the runtime in the
 * process reads it, each FMU's binary being its own copy): a name only this runtime sets. */
#define FOUND_BY_ATTRIBUTE "_fascdf_python_found_by"

/* Start the interpreter of `library`: the found Python's (found != NULL) as if its own
 * `python` had been started (a venv's pyvenv.cfg, its site-packages, sys.executable), or a
 * libpython already in the process that nobody started (the prefix from its location). */
static int start_interpreter(const char *library, const FoundPython *found, char *reason, size_t reason_size) {
    if (!getenv("PYTHONHOME")) {
        char version[16], prefix[4096] = "", encodings[4200];
        major_minor(version, sizeof version);
        snprintf(encodings, sizeof encodings, "%s/encodings", found ? found->stdlib : "");
        if (found ? !is_directory(encodings) : find_prefix(library, version, prefix, sizeof prefix) != 0) {
            /* Py_InitializeEx would abort the host instead of returning an error */
            snprintf(reason, reason_size,
                     "cannot find the standard library of %s (no %s); set PYTHONHOME to that Python's prefix",
                     library, found ? encodings : "lib/python3.X/encodings in its parent folders");
            return -1;
        }
        if (found && py.Py_SetProgramName) {
            set_location(py.Py_SetProgramName, found->executable);
        } else {
            set_location(py.Py_SetPythonHome, found ? found->prefix : prefix);
        }
    }
    py.Py_InitializeEx(0); /* 0: no signal handlers in the host */
    started_here = 1;
    /* nothing written beside the FMU's modules (their folder may be read-only, or shared) */
    py.PySys_SetObject("dont_write_bytecode", py.true_);
    PyObject *how = py.PyUnicode_FromString(found ? found->how : "a libpython already loaded");
    py.PySys_SetObject(FOUND_BY_ATTRIBUTE, how);
    python_release(how);
    int status = add_site_folders(found ? found->site_packages : "", reason, reason_size);
    if (status == 0) status = add_site_folders(getenv("FASCDF_PYTHON_SITE_PACKAGES"), reason, reason_size);
    py.PyEval_SaveThread(); /* the GIL is taken per call from now on, from any thread */
    return status;
}

int python_attach(char *reason, size_t reason_size) {
    pthread_mutex_lock(&attach_lock);
    if (attached) {
        pthread_mutex_unlock(&attach_lock);
        return 0;
    }
    limit_blas_threads();
    int status = -1;
    /* An interpreter whose symbols are global in the process (a Python host, or libpython
     * loaded earlier by this runtime) is joined; loading a second libpython would start a
     * second, independent interpreter. */
    void *handle = RTLD_DEFAULT;
    char host_library[4096];
    const char *library = host_library;
    static FoundPython found_python; /* under the lock */
    const FoundPython *found = NULL;
    Dl_info where;
    void *probe = dlsym(RTLD_DEFAULT, "Py_IsInitialized");
    if (probe && dladdr(probe, &where) && where.dli_fname) {
        snprintf(host_library, sizeof host_library, "%s", where.dli_fname);
    } else {
        if (python_discover(&found_python, reason, reason_size) != 0) goto done;
        found = &found_python;
        library = found->libpython;
        handle = dlopen(library, RTLD_NOW | RTLD_GLOBAL); /* global: numpy's extensions need its symbols */
        if (!handle) {
            snprintf(reason, reason_size, "cannot load the libpython of %s (%s): %s; set FASCDF_PYTHON to "
                     "another Python", found->program, found->how, dlerror());
            goto done;
        }
    }
    if (resolve(handle, library, reason, reason_size) != 0) goto done;
    if (py.Py_IsInitialized()) {
        status = 0;
    } else {
        status = start_interpreter(library, found, reason, reason_size);
    }
done:
    if (status == 0) attached = 1;
    pthread_mutex_unlock(&attach_lock);
    return status;
}

void python_missing_module_hint(const char *text, char *hint, size_t hint_size) {
    /* the package: the top-level name in "No module named 'scipy.linalg'" */
    char package[128] = "the missing package";
    const char *quote = strchr(text, '\'');
    size_t n = quote ? strcspn(quote + 1, "'.") : 0;
    if (n && n < sizeof package) snprintf(package, sizeof package, "%.*s", (int)n, quote + 1);
    const char *python = python_utf8(py.PySys_GetObject("executable")); /* borrowed */
    if (!python[0]) python = "python3";
    PyObject *found_by = py.PySys_GetObject(FOUND_BY_ATTRIBUTE); /* borrowed; NULL without an exception */
    if (found_by) {
        snprintf(hint, hint_size, " [the FMU runs in %s (found as %s): install %s there (%s -m pip install %s) "
                 "or set FASCDF_PYTHON to a Python that has it]", python, python_utf8(found_by), package, python,
                 package);
    } else {
        snprintf(hint, hint_size, " [the FMU runs in this host's own Python, %s: install %s there (%s -m pip "
                 "install %s); FASCDF_PYTHON has no effect in a Python host]", python, package, python, package);
    }
}

PyObject *python_bytecode_off(void) {
    PyObject *previous = py.PySys_GetObject("dont_write_bytecode"); /* borrowed */
    if (!previous) return NULL;
    py.Py_IncRef(previous);
    py.PySys_SetObject("dont_write_bytecode", py.true_);
    return previous;
}

void python_bytecode_restore(PyObject *previous) {
    if (!previous) return;
    py.PySys_SetObject("dont_write_bytecode", previous);
    python_release(previous);
}

const char *python_utf8(PyObject *object) {
    if (!object) return "";
    const char *text = py.PyUnicode_AsUTF8AndSize(object, NULL);
    if (!text) {
        py.PyErr_Clear();
        return "";
    }
    return text;
}

/* str(attribute) of an object, written into text; "" when missing. */
static void attribute_text(PyObject *object, const char *name, char *text, size_t text_size) {
    text[0] = '\0';
    PyObject *value = object ? py.PyObject_GetAttrString(object, name) : NULL;
    PyObject *string = value ? py.PyObject_Str(value) : NULL;
    if (string) snprintf(text, text_size, "%s", python_utf8(string));
    python_release(string);
    python_release(value);
    py.PyErr_Clear();
}

/* " (file.py:12 in function)" of the innermost frame of a traceback. */
static void location_text(PyObject *traceback, char *text, size_t text_size) {
    text[0] = '\0';
    if (!traceback || traceback == py.none) return;
    py.Py_IncRef(traceback);
    PyObject *last = traceback;
    for (int depth = 0; depth < 1000; depth++) {
        PyObject *next = py.PyObject_GetAttrString(last, "tb_next");
        if (!next || next == py.none) {
            python_release(next);
            break;
        }
        python_release(last);
        last = next;
    }
    py.PyErr_Clear();
    PyObject *frame = py.PyObject_GetAttrString(last, "tb_frame");
    PyObject *code = frame ? py.PyObject_GetAttrString(frame, "f_code") : NULL;
    char file[512], function[128], line[32];
    attribute_text(code, "co_filename", file, sizeof file);
    attribute_text(code, "co_name", function, sizeof function);
    attribute_text(last, "tb_lineno", line, sizeof line);
    python_release(code);
    python_release(frame);
    python_release(last);
    py.PyErr_Clear();
    const char *base = strrchr(file, '/');
    if (file[0]) snprintf(text, text_size, " (%s:%s in %s)", base ? base + 1 : file, line, function);
}

void python_exception_text(char *text, size_t text_size) {
    PyObject *type = NULL, *value = NULL, *traceback = NULL;
    py.PyErr_Fetch(&type, &value, &traceback);
    if (!type) {
        snprintf(text, text_size, "unknown error (no Python exception set)");
        return;
    }
    py.PyErr_NormalizeException(&type, &value, &traceback);
    char name[128], message[2048], location[700];
    attribute_text(type, "__name__", name, sizeof name);
    message[0] = '\0';
    PyObject *string = value ? py.PyObject_Str(value) : NULL;
    if (string) snprintf(message, sizeof message, "%s", python_utf8(string));
    python_release(string);
    py.PyErr_Clear();
    location_text(traceback, location, sizeof location);
    if (message[0]) {
        snprintf(text, text_size, "%s: %s%s", name, message, location);
    } else {
        snprintf(text, text_size, "%s%s", name, location);
    }
    python_release(type);
    python_release(value);
    python_release(traceback);
}
