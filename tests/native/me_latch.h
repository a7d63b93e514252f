/* The joint event model of the continuous-mode tests (in tests/native/me_shell.c): a latch whose
 * discrete state follows its input at events, so that one component's event must reach another
 * within the same event iteration (fascdf.sim.continuous's joint event iteration).
 *
 * value references (r[]):
 *   1 u          input
 *   2 x          output   x' = q
 *   3 q          output   discrete: at every event q = (time >= t_switch) XOR (u > 0.5); when that
 *                         changes q, the FMU asks for another event iteration (as a flattened
 *                         Modelica model does while pre(q) <> q)
 *   4 t_switch   parameter (a time event; never by default)
 *   5 updates    output   how many NewDiscreteStates / UpdateDiscreteStates calls so far
 */
#ifndef MODEL_FUNCTIONS
#define MODEL_NX 1
#define MODEL_NZ 0
#define MODEL_NR 17
#define MODEL_DER_VR 16         /* 16: der(x) */
#define MODEL_INDICATOR_VR 17   /* no event indicators: never written */

typedef struct {
    int unused;
} Model;

#else
enum { U = 1, X, Q, T_SWITCH, UPDATES };

static void model_defaults(Shell *s) { s->r[T_SWITCH] = 1e300; }

static double latch(const Shell *s)
{
    return (s->time >= s->r[T_SWITCH]) != (s->r[U] > 0.5) ? 1.0 : 0.0;
}

static void model_initialize(Shell *s)
{
    s->x[0] = 0.0;
    s->r[Q] = latch(s);
}

static void model_outputs(Shell *s) { s->r[X] = s->x[0]; }
static void model_derivatives(Shell *s, double *dx) { dx[0] = s->r[Q]; }
static void model_indicators(Shell *s, double *z) { (void)s; (void)z; }
static int model_step_event(Shell *s) { (void)s; return 0; }

static void model_event(Shell *s, EventResult *e)
{
    const double q = latch(s);
    s->r[UPDATES] += 1.0;
    if (q != s->r[Q]) {
        s->r[Q] = q;
        e->needs_update = 1;
    }
    if (s->time < s->r[T_SWITCH]) {
        e->next_defined = 1;
        e->next_time = s->r[T_SWITCH];
    }
}
#endif
