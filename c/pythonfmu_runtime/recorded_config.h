/* Where the building environment's Python lives, recorded by `fascdf build` into a generated
 * recorded_config.c (not in the repository; see README.md). Each value has an environment
 * variable that overrides it at run time. */
#ifndef FASCDF_RECORDED_CONFIG_H
#define FASCDF_RECORDED_CONFIG_H

/* libpython3.X.so of the building interpreter (FASCDF_LIBPYTHON overrides). */
extern const char fascdf_recorded_libpython[];
/* The building environment's Python executable (a venv's python, say): the program name of
 * an interpreter this runtime starts with the recorded libpython, so that Python sets up
 * that environment (pyvenv.cfg, its site-packages, sys.executable) as if started from it. */
extern const char fascdf_recorded_python_executable[];
/* The building environment's site-packages folders, ':'-separated
 * (FASCDF_PYTHON_SITE_PACKAGES overrides). */
extern const char fascdf_recorded_site_packages[];

#endif
