/* etasl_step: one tick's QP data, checks and DAQP solve in one C call (see etasl/solver/native.py).

   Compiled together with CasADi's generated QP-data function (QP_DATA, QP_DATA_WORK: its name, set
   with -D) and DAQP's C library. Each bound problem has its own Step (etasl_step_new): nothing is
   shared between problems, so several controllers and problems can be alive at once. */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include "api.h"
#include "utils.h"
#include "auxiliary.h"

typedef long long int casadi_int;
int QP_DATA(const double **arg, double **res, casadi_int *iw, double *w, int mem);
int QP_DATA_WORK(casadi_int *sz_arg, casadi_int *sz_res, casadi_int *sz_iw, casadi_int *sz_w);

enum { SOLVED = 1, FAULT = -1, NOT_FINITE = -2, QP_FAILED = -3, EVALUATION_FAILED = -4 };

typedef struct {
    /* the problem's buffers (numpy arrays the Python side keeps alive as long as this Step) */
    double *H, *A, *x;
    double *factored_H; /* the H that DAQP's factor is of: an unchanged H is not factored again */
    long long *info; /* iterations, exit flag, ns of: evaluation, DAQP update, DAQP solve */
    int n, mi, nx, m, n_weights, n_monitors, timing, ready;
    const double *h_velocity, *slack_weights, *g, *row_jacobian, *lower, *upper, *monitors, *weights;
    /* routes of the solution (etasl_step_route): robot velocities, feature and time integration */
    int routed, n_robot, n_robot_columns, n_feature_columns;
    long long *robot_columns, *robot_positions, *feature_columns, *feature_positions, time_index;
    double *qdot, *state;
    const double *dt;
    /* CasADi's work arrays */
    const double **arg;
    double **res;
    casadi_int *iw;
    double *w;
    /* DAQP */
    DAQPProblem qp;
    DAQPWorkspace work;
    DAQPSettings settings;
    DAQPResult result;
    int *sense;
    unsigned char *equality;
} Step;

static long long nanoseconds(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (long long)t.tv_sec * 1000000000LL + t.tv_nsec;
}

static void drop(Step *s) {
    if (s->ready) {
        s->work.settings = NULL; /* s->settings is not DAQP's to free */
        free_daqp_workspace(&s->work);
        free_daqp_ldp(&s->work);
    }
    memset(&s->work, 0, sizeof s->work);
    s->ready = 0;
}

void etasl_step_free(Step *s) {
    if (s == NULL) return;
    drop(s);
    free(s->arg); free(s->res); free(s->iw); free(s->w); free(s->sense); free(s->equality); free(s->factored_H);
    free(s);
}

/* sizes: n, mi, mh, n_monitors, n_weights; offsets (in out): h_velocity, slack_weights, g,
   row_jacobian, lower, upper, monitors, weights; settings: primal_tol, pivot_tol, iter_limit.
   NULL when the work arrays cannot be allocated. */
Step *etasl_step_new(const double *z, double *out, double *H, double *A, double *x, long long *info,
                     const long long *sizes, const long long *offsets, const double *settings) {
    casadi_int sz_arg, sz_res, sz_iw, sz_w;
    Step *s = calloc(1, sizeof(Step));
    if (s == NULL || QP_DATA_WORK(&sz_arg, &sz_res, &sz_iw, &sz_w)) { free(s); return NULL; }
    s->H = H; s->A = A; s->x = x; s->info = info;
    s->n = (int)sizes[0]; s->mi = (int)sizes[1]; s->nx = s->n + s->mi; s->m = (int)sizes[2] + s->mi;
    s->n_monitors = (int)sizes[3]; s->n_weights = (int)sizes[4];
    s->h_velocity = out + offsets[0]; s->slack_weights = out + offsets[1]; s->g = out + offsets[2];
    s->row_jacobian = out + offsets[3]; s->lower = out + offsets[4]; s->upper = out + offsets[5];
    s->monitors = out + offsets[6]; s->weights = out + offsets[7];
    s->arg = calloc(sz_arg > 1 ? sz_arg : 1, sizeof(double *));
    s->res = calloc(sz_res > 1 ? sz_res : 1, sizeof(double *));
    s->iw = calloc(sz_iw > 1 ? sz_iw : 1, sizeof(casadi_int));
    s->w = calloc(sz_w > 1 ? sz_w : 1, sizeof(double));
    s->sense = calloc(s->nx + s->m + 1, sizeof(int));
    s->equality = calloc(s->m + 1, 1);
    s->factored_H = calloc((size_t)s->nx * s->nx + 1, sizeof(double));
    if (!s->arg || !s->res || !s->iw || !s->w || !s->sense || !s->equality || !s->factored_H) {
        etasl_step_free(s);
        return NULL;
    }
    s->arg[0] = z;
    s->res[0] = out;
    daqp_default_settings(&s->settings);
    s->settings.primal_tol = settings[0];
    s->settings.pivot_tol = settings[1];
    s->settings.iter_limit = (int)settings[2];
    return s;
}

void etasl_step_reset(Step *s) { drop(s); }

void etasl_step_timing(Step *s, int on) { s->timing = on; }

/* After a solved step: qdot[robot_positions] = x[robot_columns] (zero elsewhere), the state's
   features state[feature_positions] += x[feature_columns] dt and its time state[time_index] += dt
   (none when time_index < 0), as the controller's tick does on its Python path.
   sizes: n_robot, n_robot_columns, n_feature_columns, time_index. */
void etasl_step_route(Step *s, double *qdot, double *state, const double *dt, const long long *sizes,
                      long long *robot_columns, long long *robot_positions, long long *feature_columns,
                      long long *feature_positions) {
    s->qdot = qdot; s->state = state; s->dt = dt;
    s->n_robot = (int)sizes[0]; s->n_robot_columns = (int)sizes[1]; s->n_feature_columns = (int)sizes[2];
    s->time_index = sizes[3];
    s->robot_columns = robot_columns; s->robot_positions = robot_positions;
    s->feature_columns = feature_columns; s->feature_positions = feature_positions;
    s->routed = 1;
}

static void route(Step *s) {
    int i;
    double dt = *s->dt;
    for (i = 0; i < s->n_robot; i++) s->qdot[i] = 0.0;
    for (i = 0; i < s->n_robot_columns; i++) s->qdot[s->robot_positions[i]] = s->x[s->robot_columns[i]];
    for (i = 0; i < s->n_feature_columns; i++) s->state[s->feature_positions[i]] += s->x[s->feature_columns[i]] * dt;
    if (s->time_index >= 0) s->state[s->time_index] += dt;
}

/* Copies the velocity block of H and the rows' Jacobian into H and A when there are slacks (the
   slack columns of A were set once by the caller), as CompiledProblem.evaluate does. */
static void fill_slack_blocks(Step *s) {
    int i, j;
    for (i = 0; i < s->n; i++) memcpy(s->H + (long)i * s->nx, s->h_velocity + (long)i * s->n, s->n * sizeof(double));
    for (i = 0; i < s->mi; i++) s->H[(long)(s->n + i) * s->nx + s->n + i] = s->slack_weights[i];
    for (j = 0; j < s->m; j++) memcpy(s->A + (long)j * s->nx, s->row_jacobian + (long)j * s->n, s->n * sizeof(double));
}

static int set_up(Step *s) {
    int i, flag;
    drop(s);
    for (i = 0; i < s->nx + s->m; i++) s->sense[i] = 0;
    for (i = 0; i < s->m; i++) if (s->equality[i]) s->sense[s->nx + i] = ACTIVE + IMMUTABLE;
    s->qp.n = s->nx; s->qp.m = s->nx + s->m; s->qp.ms = s->nx;
    s->qp.H = s->H; s->qp.f = (double *)s->g; s->qp.A = s->A;
    s->qp.bupper = (double *)s->upper; s->qp.blower = (double *)s->lower; s->qp.sense = s->sense;
    s->work.settings = &s->settings;
    flag = setup_daqp(&s->qp, &s->work, NULL);
    if (flag < 0) { s->work.settings = NULL; memset(&s->work, 0, sizeof s->work); return flag; }
    memcpy(s->factored_H, s->H, (size_t)s->nx * s->nx * sizeof(double));
    s->ready = 1;
    return flag;
}

/* New H, f, A and bounds. DAQP 0.5 drops the working set when M changes but keeps the constraints
   marked active, which it would then never add again: adding them back is the hot start. */
static int update(Step *s) {
    int i, flag, mask = UPDATE_M + UPDATE_v + UPDATE_d;
    size_t size = (size_t)s->nx * s->nx * sizeof(double);
    if (memcmp(s->factored_H, s->H, size) != 0) { /* constant weights leave H as it was */
        memcpy(s->factored_H, s->H, size);
        mask += UPDATE_Rinv;
        /* A diagonal H leaves its factor in RinvD and Rinv NULL; DAQP 0.5 would then take the NULL
           for RinvD at the next diagonal H (the set-up path, which this mirrors, starts from Rinv). */
        if (s->work.RinvD != NULL && s->work.Rinv == NULL) { s->work.Rinv = s->work.RinvD; s->work.RinvD = NULL; }
    }
    flag = update_ldp(mask, &s->work);
    if (flag < 0) return flag;
    if (activate_constraints(&s->work) >= 0) return 1;
    reset_daqp_workspace(&s->work); /* the last set is singular now: start from the equalities */
    for (i = 0; i < s->nx + s->m; i++) if (!(s->work.sense[i] & IMMUTABLE)) s->work.sense[i] &= ~ACTIVE;
    return activate_constraints(&s->work);
}

/* The checks of the Python path (etasl.solver.diagnosis.numerical_fault, DaqpBackend.solve_stacked):
   SOLVED when the QP data may go to DAQP. */
static int check(Step *s) {
    int i;
    double sum = 0.0;
    for (i = 0; i < s->n_weights; i++) if (!(s->weights[i] >= 0)) return FAULT;
    for (i = 0; i < s->n_monitors; i++) if (isnan(s->monitors[i])) return FAULT;
    /* what the function gave: the slack parts of H and A are constants set once */
    for (i = 0; i < s->n * s->n; i++) sum += s->h_velocity[i];
    for (i = 0; i < s->mi; i++) sum += s->slack_weights[i];
    for (i = 0; i < s->nx; i++) sum += s->g[i];
    for (i = 0; i < s->m * s->n; i++) sum += s->row_jacobian[i];
    if (!isfinite(sum)) return NOT_FINITE;
    for (i = 0; i < s->nx + s->m; i++) if (isnan(s->lower[i]) || isnan(s->upper[i])) return NOT_FINITE;
    return SOLVED;
}

/* Whether the equality rows (lower == upper) changed since DAQP was set up (they are its
   immutable rows: a change needs a new set-up). */
static int equalities_changed(Step *s) {
    int i, changed = !s->ready;
    for (i = 0; i < s->m; i++) {
        unsigned char e = s->lower[s->nx + i] == s->upper[s->nx + i];
        if (e != s->equality[i]) { s->equality[i] = e; changed = 1; }
    }
    return changed;
}

int etasl_step(Step *s) {
    long long t0 = 0, t1 = 0, t2 = 0, t3 = 0;
    int i, flag;
    double sum = 0.0;
    if (s->timing) t0 = nanoseconds();
    if (QP_DATA(s->arg, s->res, s->iw, s->w, 0)) return EVALUATION_FAILED;
    if (s->mi) fill_slack_blocks(s);
    if (s->timing) t1 = nanoseconds();
    if ((flag = check(s)) != SOLVED) return flag;
    flag = equalities_changed(s) ? set_up(s) : update(s);
    if (flag < 0) { drop(s); s->info[1] = flag; return QP_FAILED; }
    if (s->timing) t2 = nanoseconds();
    s->result.x = s->x;
    s->result.lam = NULL;
    daqp_solve(&s->result, &s->work);
    if (s->timing) {
        t3 = nanoseconds();
        s->info[2] = t1 - t0; s->info[3] = t2 - t1; s->info[4] = t3 - t2;
    }
    s->info[0] = s->result.iter;
    s->info[1] = s->result.exitflag;
    if (s->result.exitflag <= 0) { drop(s); return QP_FAILED; }
    for (i = 0; i < s->nx; i++) sum += s->x[i];
    if (!isfinite(sum)) { drop(s); return QP_FAILED; }
    if (s->routed) route(s);
    return SOLVED;
}
