/* Finding the Python the runtime starts when the host process has none (README.md, "Where
 * Python comes from"): the interpreter named by FASCDF_PYTHON, else the python3 on PATH, is
 * run once and asked for its libpython, standard library and site-packages. Nothing about
 * the build machine's Python is recorded in the FMU. */
#ifndef FASCDF_PYTHON_DISCOVERY_H
#define FASCDF_PYTHON_DISCOVERY_H

#include <stddef.h>

/* The oldest CPython minor version the runtime starts (3.10: the FMUs' code is tested with
 * CPython 3.10 to 3.13, tests/test_relocatable.py). */
#define FASCDF_PYTHON_MIN_MINOR 10

typedef struct {
    char how[32];              /* "FASCDF_PYTHON" or "the python3 on PATH", for messages */
    char program[4096];        /* what was run: FASCDF_PYTHON's value, or "python3" */
    char version[16];          /* "3.12" */
    char libpython[4096];      /* its shared libpython (symbolic links resolved) */
    char executable[4096];     /* its sys.executable (a venv's python stays the venv's) */
    char prefix[4096];         /* its sys.base_prefix */
    char stdlib[4096];         /* its standard library folder */
    char site_packages[16384]; /* its site-packages folders, ':'-separated */
} FoundPython;

/* Run FASCDF_PYTHON (else python3 from PATH) and fill `found`. 0 on success; -1 with a
 * one-line reason naming what to install or set. */
int python_discover(FoundPython *found, char *reason, size_t reason_size);

#endif
