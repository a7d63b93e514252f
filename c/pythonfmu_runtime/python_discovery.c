/* Finding a Python to start: run FASCDF_PYTHON (else python3 from PATH) once with a small
 * query and read its answer (see python_discovery.h). The child gets /dev/null as stdin and
 * one pipe for stdout and stderr; nothing of it outlives the call. */
#define _GNU_SOURCE
#include "python_discovery.h"

#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

extern char **environ;

/* A Python that needs longer than this to print a few lines is taken as broken (a pyenv shim
 * or a cold network file system take a second or two). */
#define QUERY_TIMEOUT_MS 60000
#define ANSWER_SIZE 65536
#define MARKER "fascdf-python-query\n"

/* What the found Python prints: after the marker, one value a line. Written so that any
 * Python, even 2, prints at least its version, which the runtime then refuses readably. */
static const char query[] =
    "import sys\n"
    "w = sys.stdout.write\n"
    "w('" "fascdf-python-query" "\\n%d.%d\\n' % tuple(sys.version_info[:2]))\n"
    "if sys.version_info[0] >= 3:\n"
    "    import os, site, sysconfig\n"
    "    c = sysconfig.get_config_var\n"
    "    names = [n for n in (c('INSTSONAME'), c('LDLIBRARY')) if n and '.so' in n]\n"
    "    folders = [f for f in (c('LIBDIR'), c('LIBPL'), os.path.join(sys.base_prefix, 'lib')) if f]\n"
    "    found = [os.path.join(f, n) for n in names for f in folders if os.path.isfile(os.path.join(f, n))]\n"
    "    sites = site.getsitepackages() + ([site.getusersitepackages()] if site.ENABLE_USER_SITE else [])\n"
    "    w('\\n'.join([os.path.realpath(found[0]) if found else '', ' or '.join(names) or 'libpython3.X.so',\n"
    "                 c('LIBDIR') or '?', sys.executable, sys.base_prefix, sysconfig.get_path('stdlib'),\n"
    "                 ':'.join(p for p in sites if os.path.isdir(p) and ':' not in p), 'end', '']))\n";

static long elapsed_ms(const struct timespec *start) {
    struct timespec now;
    clock_gettime(CLOCK_MONOTONIC, &now);
    return (now.tv_sec - start->tv_sec) * 1000L + (now.tv_nsec - start->tv_nsec) / 1000000L;
}

/* Run `program -c query`; its output (stdout and stderr) into `answer`. Returns 0 when it
 * ran (exit_status: its exit status, 128 + signal, or -1 if unknown: a host that ignores
 * SIGCHLD reaps children itself), or the errno of a failed start. */
static int run_query(const char *program, char *answer, size_t answer_size, int *exit_status) {
    int fds[2];
    if (pipe2(fds, O_CLOEXEC) != 0) return errno;
    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    posix_spawn_file_actions_addopen(&actions, 0, "/dev/null", O_RDONLY, 0);
    posix_spawn_file_actions_adddup2(&actions, fds[1], 1);
    posix_spawn_file_actions_adddup2(&actions, fds[1], 2);
    char *argv[] = {(char *)program, "-c", (char *)query, NULL};
    pid_t pid;
    int error = posix_spawnp(&pid, program, &actions, NULL, argv, environ);
    posix_spawn_file_actions_destroy(&actions);
    close(fds[1]);
    if (error != 0) {
        close(fds[0]);
        return error;
    }
    struct timespec start;
    clock_gettime(CLOCK_MONOTONIC, &start);
    size_t used = 0;
    for (;;) {
        long left = QUERY_TIMEOUT_MS - elapsed_ms(&start);
        struct pollfd ready = {.fd = fds[0], .events = POLLIN};
        int polled = left > 0 ? poll(&ready, 1, (int)left) : 0;
        if (polled < 0 && errno == EINTR) continue;
        if (polled <= 0) {
            kill(pid, SIGKILL);
            break;
        }
        char sink[4096];
        int full = used + 1 >= answer_size;
        ssize_t n = full ? read(fds[0], sink, sizeof sink) : read(fds[0], answer + used, answer_size - 1 - used);
        if (n < 0 && errno == EINTR) continue;
        if (n <= 0) break;
        if (!full) used += (size_t)n;
    }
    answer[used] = '\0';
    close(fds[0]);
    int status = 0;
    pid_t waited;
    while ((waited = waitpid(pid, &status, 0)) < 0 && errno == EINTR) {
    }
    *exit_status = waited != pid ? -1 : WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
    return 0;
}

/* The last non-empty line of text (what a failing Python printed last), into line. */
static void last_line(const char *text, char *line, size_t line_size) {
    size_t end = strlen(text);
    while (end && (text[end - 1] == '\n' || text[end - 1] == '\r' || text[end - 1] == ' ')) end--;
    size_t begin = end;
    while (begin && text[begin - 1] != '\n') begin--;
    snprintf(line, line_size, "%.*s", (int)(end - begin), text + begin);
}

static int copy_line(char **cursor, char *field, size_t field_size) {
    char *line = strsep(cursor, "\n");
    if (!line) return -1;
    snprintf(field, field_size, "%s", line);
    return 0;
}

int python_discover(FoundPython *found, char *reason, size_t reason_size) {
    memset(found, 0, sizeof *found);
    const char *configured = getenv("FASCDF_PYTHON");
    int from_variable = configured && configured[0];
    snprintf(found->program, sizeof found->program, "%s", from_variable ? configured : "python3");
    snprintf(found->how, sizeof found->how, "%s", from_variable ? "FASCDF_PYTHON" : "the python3 on PATH");
    static char answer[ANSWER_SIZE]; /* under python_attach's lock */
    int exit_status = 0;
    int error = run_query(found->program, answer, sizeof answer, &exit_status);
    if (error != 0 && from_variable) {
        snprintf(reason, reason_size,
                 "FASCDF_PYTHON=%s cannot be run (%s): set it to the python executable of a CPython 3.%d or "
                 "later that has numpy and scipy", configured, strerror(error), FASCDF_PYTHON_MIN_MINOR);
        return -1;
    }
    if (error != 0) {
        char cause[256] = "there is no python3 on PATH";
        if (error != ENOENT) snprintf(cause, sizeof cause, "the python3 on PATH cannot be run (%s)", strerror(error));
        snprintf(reason, reason_size,
                 "no Python found: FASCDF_PYTHON is not set and %s; install CPython 3.%d or later with numpy and "
                 "scipy, or set FASCDF_PYTHON to the python executable of one", cause, FASCDF_PYTHON_MIN_MINOR);
        return -1;
    }
    char *cursor = strstr(answer, MARKER);
    char printed[512];
    last_line(answer, printed, sizeof printed);
    if (!cursor) {
        snprintf(reason, reason_size,
                 "%s (%s) is not a working Python (exit status %d%s%s); set FASCDF_PYTHON to the python "
                 "executable of a CPython 3.%d or later that has numpy and scipy", found->program, found->how,
                 exit_status, printed[0] ? ": " : "", printed, FASCDF_PYTHON_MIN_MINOR);
        return -1;
    }
    cursor += strlen(MARKER);
    copy_line(&cursor, found->version, sizeof found->version);
    int major = 0, minor = 0;
    if (sscanf(found->version, "%d.%d", &major, &minor) != 2 || major != 3 || minor < FASCDF_PYTHON_MIN_MINOR) {
        snprintf(reason, reason_size,
                 "%s (%s) is Python %s; the FMU needs CPython 3.%d or later: set FASCDF_PYTHON to the python "
                 "executable of one (with numpy and scipy)", found->program, found->how, found->version,
                 FASCDF_PYTHON_MIN_MINOR);
        return -1;
    }
    char looked_for[1024], library_folder[4096], end[8] = "";
    if (copy_line(&cursor, found->libpython, sizeof found->libpython) || copy_line(&cursor, looked_for, sizeof looked_for) ||
        copy_line(&cursor, library_folder, sizeof library_folder) ||
        copy_line(&cursor, found->executable, sizeof found->executable) ||
        copy_line(&cursor, found->prefix, sizeof found->prefix) || copy_line(&cursor, found->stdlib, sizeof found->stdlib) ||
        copy_line(&cursor, found->site_packages, sizeof found->site_packages) || copy_line(&cursor, end, sizeof end) ||
        strcmp(end, "end") != 0) {
        snprintf(reason, reason_size, "%s (%s, Python %s) did not answer the runtime's query (exit status %d%s%s)",
                 found->program, found->how, found->version, exit_status, printed[0] ? ": " : "", printed);
        return -1;
    }
    if (!found->libpython[0]) {
        snprintf(reason, reason_size,
                 "%s (%s, Python %s) has no shared libpython (no %s in %s): install it (Debian, Ubuntu: "
                 "apt-get install libpython%s) or set FASCDF_PYTHON to a Python built with --enable-shared",
                 found->program, found->how, found->version, looked_for, library_folder, found->version);
        return -1;
    }
    if (!found->executable[0]) snprintf(found->executable, sizeof found->executable, "%s", found->program);
    return 0;
}
