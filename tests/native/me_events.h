/* The event model of the ME tests (in tests/native/me_shell.c): one FMU with every kind of event.
 *
 * value references (r[]):
 *   1 u          input    added to the ramp's rate
 *   2 x          output   ramp: x' = rate + u, rate = 1 until t_switch, then -2 (a time event)
 *   3 h, 4 v     outputs  bouncing ball: h' = v, v' = -g; at h = 0 falling, v = -e v (a state event)
 *   5 bounces    output   how many bounces so far
 *   6 c1, 7 c2   outputs  a point on the unit circle: c1' = -c2, c2' = c1; after an integrator step
 *                         that leaves |c| - 1 beyond renorm_tol, a step event puts it back on the circle
 *   8 renormalisations  output   how many step events
 *   9 y          output   2 u + x (direct feedthrough of u)
 *  10 t_switch, 11 e, 12 renorm_tol, 13 terminate_time (a time event that sets terminateSimulation),
 *  14 g, 15 h0   parameters
 *  22 fail_time (from then on GetDerivatives returns Error), 23 chatter_time (from then on every
 *  integrator step asks for Event Mode and the discrete states never settle), 24 nan_time (from
 *  then on der(x) is NaN): parameters for the tests of failures, never reached by default
 */
#ifndef MODEL_FUNCTIONS
#define MODEL_NX 5
#define MODEL_NZ 1
#define MODEL_NR 24
#define MODEL_DER_VR 16        /* 16..20: der(x), der(h), der(v), der(c1), der(c2) */
#define MODEL_INDICATOR_VR 21  /* 21: the event indicator h */

typedef struct {
    double rate;
    int renormalise;
} Model;

#else
enum { U = 1, X, H, V, BOUNCES, C1, C2, RENORMS, Y, T_SWITCH, E, RENORM_TOL, T_TERMINATE, G, H0 };
enum { T_FAIL = 22, T_CHATTER, T_NAN };

static void model_defaults(Shell *s)
{
    s->r[T_SWITCH] = 0.35;
    s->r[E] = 0.7;
    s->r[RENORM_TOL] = 1e-9;
    s->r[T_TERMINATE] = 1e300;
    s->r[G] = 9.81;
    s->r[H0] = 1.0;
    s->r[T_FAIL] = s->r[T_CHATTER] = s->r[T_NAN] = 1e300;
    s->m.rate = 1.0;
}

static void model_initialize(Shell *s)
{
    s->x[0] = 0.0;
    s->x[1] = s->r[H0];
    s->x[2] = 0.0;
    s->x[3] = 1.0;
    s->x[4] = 0.0;
    s->m.rate = s->time < s->r[T_SWITCH] ? 1.0 : -2.0;
}

static void model_outputs(Shell *s)
{
    s->r[X] = s->x[0];
    s->r[H] = s->x[1];
    s->r[V] = s->x[2];
    s->r[C1] = s->x[3];
    s->r[C2] = s->x[4];
    s->r[Y] = 2.0 * s->r[U] + s->x[0];
}

static void model_derivatives(Shell *s, double *dx)
{
    dx[0] = s->time >= s->r[T_NAN] ? NAN : s->m.rate + s->r[U];
    if (s->time >= s->r[T_FAIL])
        s->failed = 1;
    dx[1] = s->x[2];
    dx[2] = -s->r[G];
    dx[3] = -s->x[4];
    dx[4] = s->x[3];
}

static void model_indicators(Shell *s, double *z)
{
    z[0] = s->x[1];
}

static double circle_error(const Shell *s)
{
    return fabs(sqrt(s->x[3] * s->x[3] + s->x[4] * s->x[4]) - 1.0);
}

static int model_step_event(Shell *s)
{
    s->m.renormalise = circle_error(s) > s->r[RENORM_TOL];
    return s->m.renormalise || s->time >= s->r[T_CHATTER];
}

static void model_event(Shell *s, EventResult *e)
{
    char message[96];
    if (s->time >= s->r[T_TERMINATE]) {
        snprintf(message, sizeof message, "terminate_time %.9g reached", s->r[T_TERMINATE]);
        shell_log(s, 0, message);
        e->terminate = 1;
    }
    if (s->time >= s->r[T_SWITCH])
        s->m.rate = -2.0;
    if (s->time >= s->r[T_CHATTER])
        e->needs_update = 1;
    if (s->x[1] <= 0.0 && s->x[2] < 0.0) {
        s->x[1] = 0.0;
        s->x[2] = -s->r[E] * s->x[2];
        s->r[BOUNCES] += 1.0;
        e->values_changed = 1;
    }
    if (s->m.renormalise) {
        const double radius = sqrt(s->x[3] * s->x[3] + s->x[4] * s->x[4]);
        s->x[3] /= radius;
        s->x[4] /= radius;
        s->r[RENORMS] += 1.0;
        s->m.renormalise = 0;
        e->values_changed = 1;
    }
    if (s->time < s->r[T_SWITCH]) {
        e->next_defined = 1;
        e->next_time = s->r[T_SWITCH];
    } else if (s->time < s->r[T_TERMINATE] && s->r[T_TERMINATE] < 1e299) {
        e->next_defined = 1;
        e->next_time = s->r[T_TERMINATE];
    }
}
#endif
