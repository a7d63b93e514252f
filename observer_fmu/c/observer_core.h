/*
 * observer_core.h - the CDF observer (23)/(33) of the manipulator, a C transcription of
 * observer_fmu/cdf_observer.py (design_observer, hold_discretisation, ManipulatorObserver).
 * No FMI here.
 *
 * State Y = [z1, z2, mu_1..mu_q] (19), n = m + q with m = 2; z2 = y' + (sigma/a) y (31).
 *
 *     Yhat' = (F - L C) Yhat + phi_bar(y) + L y + E eta(y) u,    d1_hat = S mu_hat     (23)
 *
 * L places every eigenvalue of F - L C at -alpha (Ackermann's formula); the observer is
 * discretised exactly over the step h for a forcing linear in time (one matrix exponential
 * of a 3n x 3n block), with u held and y held ("zoh") or extrapolated through the last two
 * samples ("extrapolate", the default). Every per-step operation is written in the order
 * of ManipulatorObserver.step, so both agree to round-off (see README.md).
 */
#ifndef CDFOBSERVERC_CORE_H
#define CDFOBSERVERC_CORE_H

#include "fmu_text.h"
#include "linalg.h"
#include "manipulator_interface.h" /* Q_MAX */
#include "manipulator_parameters.h"

#define OB_M 2                     /* order of the manipulator's chain (33) */
#define OB_N_MAX (OB_M + Q_MAX)    /* the largest state */

/* Relative tolerance of rank decisions: singular values below RANK_RTOL times the largest
   (cdf_observer.RANK_RTOL). */
#define OB_RANK_RTOL 1e-9

typedef enum { OB_EXTRAPOLATE, OB_ZOH } ob_input_hold;
#define OB_INPUT_HOLD_LIST "extrapolate, zoh"

/* The parameters of the observer, exactly the FMI parameters of the FMU. */
typedef struct {
    double alpha;
    mp_physical physical;
    int q;
    double W[Q_MAX][Q_MAX]; /* leading q x q block used */
    double S[Q_MAX];
    const char *input_hold;
} ob_parameters;

/* The continuous-time observer (23): F of (18) and the gain L (n entries). */
typedef struct {
    int n, q;
    double F[OB_N_MAX * OB_N_MAX]; /* row-major n x n */
    double L[OB_N_MAX];
    double S[Q_MAX];
} ob_design;

/* The sampled observer with its discretisation for one step size (ManipulatorObserver). */
typedef struct {
    ob_design design;
    ob_input_hold hold;
    double inv_a, kg, kd;          /* 1/a, M g l/a, sigma/a */
    int discretised;               /* 0 until the first step (the step size is known then) */
    double h;
    double Ad[OB_N_MAX][OB_N_MAX];
    double b0y[OB_N_MAX], b02[OB_N_MAX], b1y[OB_N_MAX], b12[OB_N_MAX];
    double state[OB_N_MAX];
    int has_previous;
    double previous_y;
    double y_end;
    la_workspace work;
} ob_observer;

/*
 * Check every parameter and place the gain: physical parameters, alpha (finite, >= 1), q,
 * the leading block of W and S (finite), input_hold, and Assumption 1 (rank H1 = q, H1 of
 * (17)). One message per broken rule, naming the parameter or the matrix; returns the
 * number of problems (0: `design` is filled).
 */
int ob_design_observer(const ob_parameters *p, ob_design *design, fmu_problems *problems);

/* Set up the sampled observer from a design; the first step discretises it. */
void ob_init(ob_observer *o, const ob_parameters *p, const ob_design *design);

/* Discretise for step size h (keeps the estimate and the last sample): 0, or -1 if an entry
 * of Ad, B0 or B1 is not finite (cdf_observer.check_propagator; the observer is then unusable). */
int ob_discretise(ob_observer *o, double h);

/* Start from Yhat(0) = 0 with the first sample y (ManipulatorObserver.reset). */
void ob_reset(ob_observer *o, double y);

/* Advance one sampling period from the sample y with u held. */
void ob_step(ob_observer *o, double y, double u);

/* S mu_hat, and z2_hat - (sigma/a) y_end with y_end the observer's own sample at the end. */
double ob_d1_hat(const ob_observer *o);
/* S mu_hat for an estimate mu_hat given apart (Model Exchange: the solver's state). */
double ob_d1_hat_of(const ob_observer *o, const double *mu_hat);
double ob_y_dot_hat(const ob_observer *o);

/* Name -> input hold; 0 on success, -1 for an unknown name. */
int ob_parse_input_hold(const char *name, ob_input_hold *hold);

#endif
