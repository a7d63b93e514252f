/* A Model Exchange component in the compiled loop: the data its doStep-shaped entry runs on.
 *
 * fascdf/sim/native_model_exchange.py fills one ml_me per component (its ctypes mirror MeComponent,
 * checked against ml_me_layout()) and hands ml_run the entry ml_me_do_step2 / ml_me_do_step3,
 * which do what fascdf/fmi/model_exchange.py's do_step does, in the same order with the same
 * arithmetic: restart on changed inputs, time events, the integrator's advance (RK4 with the
 * Illinois root finding, me_rk4.c; or CVODE, me_cvode.c, through the SUNDIALS library fmpy
 * ships, whose functions Python passes in), state and step events, the event iteration,
 * terminateSimulation. The buffers (states, indicators) are the Python integrator's own.
 */
#ifndef FASCDF_ME_COMPONENT_H
#define FASCDF_ME_COMPONENT_H

#include <stddef.h>
#include <stdint.h>

#define ML_ME_ABI_VERSION 2

enum { ML_ME_RK4 = 0, ML_ME_CVODE = 1 };

/* the FMU's functions in ml_me.functions (FMI 2 names; the FMI 3 equivalents for FMI 3) */
enum {
    ML_ME_SET_TIME = 0,
    ML_ME_SET_STATES = 1,
    ML_ME_GET_DERIVATIVES = 2,
    ML_ME_COMPLETED = 3,
    ML_ME_GET_INDICATORS = 4,
    ML_ME_ENTER_EVENT_MODE = 5,
    ML_ME_NEW_DISCRETE_STATES = 6,
    ML_ME_ENTER_CONTINUOUS_TIME_MODE = 7,
    ML_ME_GET_STATES = 8,
    ML_ME_N_FUNCTIONS = 9
};

/* the SUNDIALS functions in ml_me.sundials (CVODE only) */
enum { ML_CV_CVODE = 0, ML_CV_SET_STOP_TIME = 1, ML_CV_REINIT = 2, ML_CV_ARRAY = 3, ML_CV_N_FUNCTIONS = 4 };

/* why a step failed (ml_me.reason); the Python side raises what its own loop raises */
enum {
    ML_ME_OK = 0,
    ML_ME_STATUS = 1,            /* functions[failed_call] returned `status` (> Warning) */
    ML_ME_TERMINATE = 2,         /* functions[failed_call] set terminateSimulation at fail_time */
    ML_ME_EVENT_ITERATIONS = 3,  /* more than max_event_iterations at fail_time */
    ML_ME_SOLVER = 4,            /* CVode returned cvode_flag < 0 at fail_time */
    ML_ME_UNKNOWN = 5            /* the instance is not registered (a bug in fascdf) */
};

typedef struct {
    int32_t abi_version;
    int32_t fmi_version;          /* 2 or 3 */
    int32_t solver;               /* ML_ME_RK4 or ML_ME_CVODE */
    int32_t nx, nz;
    int32_t n_inputs;             /* the inputs compared before each step (a change restarts) */
    int32_t max_event_iterations;
    int32_t inputs_changed;       /* 1: restart at the next step (as _inputs_changed) */
    void *instance;
    void *functions[ML_ME_N_FUNCTIONS];
    double max_substep;           /* rk4 */
    double *x;                    /* nx: the states (the integrator's buffer) */
    double *z;                    /* nz: the instance's indicators (ModelExchange._z) */
    double *z_saved;              /* nz: the indicators before a restart (their signs compared) */
    double *z0, *z1;              /* rk4: the indicators at the sub-step's start and end */
    double *work;                 /* rk4: 7 nx (k1..k4, stage, x_start, trial) */
    const double *inputs;         /* n_inputs: the values the master sets */
    double *last_inputs;          /* n_inputs: the values set at the last change */
    double t;                     /* the integrator's time */
    double tret;                  /* cvode: the time CVode returned last */
    int32_t next_defined;         /* a time event is pending at next_event */
    double next_event;
    /* cvode: its memory and state vector (made by fascdf.fmi.integrators.Cvode) */
    void *cvode_mem;
    void *y;
    void *sundials[ML_CV_N_FUNCTIONS];
    /* why the last step failed */
    int32_t reason;
    int32_t failed_call;
    int32_t status;
    int32_t cvode_flag;
    double fail_time;
    /* what the compiled loop did (the Python side adds it to the integrator's statistics) */
    int64_t steps, rhs_evaluations, state_events, step_events, time_events;
} ml_me;

/* the FMU's calls (me_events.c): 0 on success, else 1 with the failure recorded in me */
int ml_me_fail(ml_me *me, int32_t reason, int32_t call, int32_t status);
int ml_me_rhs(ml_me *me, double t, const double *x, double *dx);
int ml_me_indicators(ml_me *me, double t, const double *x, double *z);
int ml_me_completed(ml_me *me, double t, const double *x, int *enter);

/* the integrators: reset from (t, x); advance towards t_stop to the time reached, with
   state_event / step_event set (0 on success, else 1 with the failure recorded) */
int ml_me_rk4_reset(ml_me *me, double t);
int ml_me_rk4_advance(ml_me *me, double t_stop, int *state_event, int *step_event);
int ml_me_cvode_reset(ml_me *me, double t);
int ml_me_cvode_advance(ml_me *me, double t_stop, int *state_event, int *step_event);

#endif
