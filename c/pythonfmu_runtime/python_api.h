/* The part of Python's C API this runtime uses, reached through function pointers.
 *
 * The runtime is not linked against libpython and does not include Python.h: it finds the
 * interpreter at run time (the one already running in the process, or libpython loaded with
 * RTLD_GLOBAL), looks up these functions by name and uses only functions of the stable ABI
 * (no macros that touch object layouts), so one binary works with any CPython 3.8+.
 * Objects are opaque pointers; reference counts go through Py_IncRef / Py_DecRef. */
#ifndef FASCDF_PYTHON_API_H
#define FASCDF_PYTHON_API_H

#include <stddef.h>
#include <sys/types.h>
#include <wchar.h>

typedef struct PyObjectOpaque PyObject;
typedef ssize_t Py_ssize_t;
typedef struct PyThreadStateOpaque PyThreadState;
typedef int PyGILStateToken; /* PyGILState_STATE is an int-sized enum */

/* X(return type, name, parameter list): every function the runtime calls. */
#define FASCDF_PYTHON_FUNCTIONS(X)                                                        \
    X(int, Py_IsInitialized, (void))                                                      \
    X(void, Py_InitializeEx, (int))                                                       \
    X(wchar_t *, Py_DecodeLocale, (const char *, size_t *))                               \
    X(const char *, Py_GetVersion, (void))                                                \
    X(PyThreadState *, PyEval_SaveThread, (void))                                         \
    X(void, PyEval_RestoreThread, (PyThreadState *))                                      \
    X(PyThreadState *, PyGILState_GetThisThreadState, (void))                             \
    X(PyGILStateToken, PyGILState_Ensure, (void))                                         \
    X(void, PyGILState_Release, (PyGILStateToken))                                        \
    X(void, Py_IncRef, (PyObject *))                                                      \
    X(void, Py_DecRef, (PyObject *))                                                      \
    X(PyObject *, PyImport_ImportModule, (const char *))                                  \
    X(PyObject *, PyModule_GetDict, (PyObject *))                                         \
    X(PyObject *, PySys_GetObject, (const char *))                                        \
    X(int, PySys_SetObject, (const char *, PyObject *))                                   \
    X(PyObject *, PyObject_GetAttrString, (PyObject *, const char *))                     \
    X(int, PyObject_HasAttrString, (PyObject *, const char *))                            \
    X(PyObject *, PyObject_Call, (PyObject *, PyObject *, PyObject *))                    \
    X(PyObject *, PyObject_CallObject, (PyObject *, PyObject *))                          \
    X(int, PyObject_IsTrue, (PyObject *))                                                 \
    X(int, PyObject_IsSubclass, (PyObject *, PyObject *))                                 \
    X(int, PyObject_IsInstance, (PyObject *, PyObject *))                                 \
    X(PyObject *, PyObject_Str, (PyObject *))                                             \
    X(PyObject *, PyTuple_New, (Py_ssize_t))                                              \
    X(int, PyTuple_SetItem, (PyObject *, Py_ssize_t, PyObject *))                         \
    X(PyObject *, PyTuple_GetItem, (PyObject *, Py_ssize_t))                              \
    X(Py_ssize_t, PyTuple_Size, (PyObject *))                                             \
    X(PyObject *, PyList_New, (Py_ssize_t))                                               \
    X(int, PyList_SetItem, (PyObject *, Py_ssize_t, PyObject *))                          \
    X(PyObject *, PyList_GetItem, (PyObject *, Py_ssize_t))                               \
    X(Py_ssize_t, PyList_Size, (PyObject *))                                              \
    X(int, PyList_Insert, (PyObject *, Py_ssize_t, PyObject *))                           \
    X(int, PyList_SetSlice, (PyObject *, Py_ssize_t, Py_ssize_t, PyObject *))             \
    X(PyObject *, PySequence_Tuple, (PyObject *))                                         \
    X(int, PySequence_Contains, (PyObject *, PyObject *))                                 \
    X(Py_ssize_t, PySequence_Index, (PyObject *, PyObject *))                             \
    X(int, PySequence_DelItem, (PyObject *, Py_ssize_t))                                  \
    X(PyObject *, PyDict_New, (void))                                                     \
    X(int, PyDict_SetItemString, (PyObject *, const char *, PyObject *))                  \
    X(PyObject *, PyDict_Values, (PyObject *))                                            \
    X(int, PyDict_SetItem, (PyObject *, PyObject *, PyObject *))                          \
    X(PyObject *, PyDict_GetItem, (PyObject *, PyObject *))                               \
    X(PyObject *, PyFloat_FromDouble, (double))                                           \
    X(double, PyFloat_AsDouble, (PyObject *))                                             \
    X(PyObject *, PyLong_FromLong, (long))                                                \
    X(PyObject *, PyLong_FromUnsignedLong, (unsigned long))                               \
    X(PyObject *, PyLong_FromLongLong, (long long))                                       \
    X(long, PyLong_AsLong, (PyObject *))                                                  \
    X(long long, PyLong_AsLongLong, (PyObject *))                                         \
    X(unsigned long long, PyLong_AsUnsignedLongLong, (PyObject *))                        \
    X(PyObject *, PyBool_FromLong, (long))                                                \
    X(PyObject *, PyUnicode_FromString, (const char *))                                   \
    X(PyObject *, PyUnicode_DecodeFSDefault, (const char *))                              \
    X(const char *, PyUnicode_AsUTF8AndSize, (PyObject *, Py_ssize_t *))                  \
    X(PyObject *, PyBytes_FromStringAndSize, (const char *, Py_ssize_t))                  \
    X(int, PyBytes_AsStringAndSize, (PyObject *, char **, Py_ssize_t *))                  \
    X(PyObject *, PyErr_Occurred, (void))                                                 \
    X(void, PyErr_Fetch, (PyObject **, PyObject **, PyObject **))                         \
    X(void, PyErr_NormalizeException, (PyObject **, PyObject **, PyObject **))            \
    X(void, PyErr_Clear, (void))

#define FASCDF_PYTHON_FIELD(ret, name, params) ret(*name) params;
typedef struct {
    FASCDF_PYTHON_FUNCTIONS(FASCDF_PYTHON_FIELD)
    /* Optional (deprecated since 3.11, may be missing in later versions): only used before
     * the runtime starts an interpreter itself. */
    void (*Py_SetPythonHome)(const wchar_t *);
    void (*Py_SetProgramName)(const wchar_t *);
    int (*PyGILState_Check)(void); /* optional (not in every version's stable ABI) */
    PyObject *none; /* the None, True and False singletons (_Py_NoneStruct, ...) */
    PyObject *true_, *false_;
} PythonApi;
#undef FASCDF_PYTHON_FIELD

/* The table, filled by python_attach(). */
extern PythonApi py;

/* Find or start the interpreter, once per process (thread-safe). On success returns 0 and
 * the GIL is NOT held. On failure returns -1 with a one-line reason in `reason`. */
int python_attach(char *reason, size_t reason_size);

/* 1 if this runtime started the interpreter, 0 if it joined one already running. */
int python_started_here(void);

/* The Python text of the pending exception, as "Type: message (file:line in function)",
 * written into `text`; the exception is cleared. The GIL must be held. */
void python_exception_text(char *text, size_t text_size);

/* The fix for a ModuleNotFoundError (`text`: its "Type: message"), as " [...]" for the log
 * line: which Python the FMU runs in (the host's own, or the one the runtime found, and
 * how) and what to install there or set. The GIL must be held. */
void python_missing_module_hint(const char *text, char *hint, size_t hint_size);

/* sys.dont_write_bytecode = True while a slave's modules are imported in a Python host (the
 * interpreter the runtime starts keeps it True): no __pycache__ in the FMU's resources.
 * Returns the previous value for python_bytecode_restore. The GIL must be held. */
PyObject *python_bytecode_off(void);
void python_bytecode_restore(PyObject *previous);

/* UTF-8 of a str object (borrowed pointer into the object, "" if it is not a str). */
const char *python_utf8(PyObject *object);

/* Drop a reference if the pointer is not NULL. */
void python_release(PyObject *object);

#endif
