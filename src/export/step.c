/* ---- the controller step: the tables and the regressors above, the algorithm below ---------
 * mmnarx::control::controller::Controller::step, operation for operation: the same sums in the
 * same order, so the controls agree with the Rust controller's to rounding.
 */

static const double mm_f64_max = 1.7976931348623157e308;

/* e^x; below -746 it is under half the smallest subnormal and rounds to +0, returned here
 * without the library's slow underflow path (a barrier term far from its bound) */
static double mm_exp(double x)
{
    return x < -746.0 ? 0.0 : exp(x);
}

/* signal s at k + off: off > 0 the predicted output, else the measured (or sent) history */
static double mm_at(const mmnarx_state *s, int sig, int off)
{
    return off > 0 ? s->future[off - 1] : s->past[sig][-off];
}

static void mm_set(mmnarx_state *s, int sig, int off, double v)
{
    if (off > 0) {
        s->future[off - 1] = v;
    } else {
        s->past[sig][-off] = v;
    }
}

static void mm_fill(mmnarx_state *s, int sig, double v)
{
    int i;
    for (i = 0; i < MMNARX_DEPTH; i++) {
        s->past[sig][i] = v;
    }
}

static void mm_rotate(double *row)
{
    int i;
    double oldest = row[MMNARX_DEPTH - 1];
    for (i = MMNARX_DEPTH - 1; i > 0; i--) {
        row[i] = row[i - 1];
    }
    row[0] = oldest;
}

/* one sample into the past, the signals and the terms; the current slot holds the oldest value
 * until written */
static void mm_shift(mmnarx_state *s)
{
    int sig, t;
    for (sig = 0; sig < MMNARX_N_SIGNALS; sig++) {
        mm_rotate(s->past[sig]);
    }
    for (t = 0; t < MMNARX_TERMS_ALLOC; t++) {
        mm_rotate(s->terms[t]);
    }
}

static double mm_dot(const double *a, const double *b, int n)
{
    double sum = -0.0;
    int i;
    for (i = 0; i < n; i++) {
        sum += a[i] * b[i];
    }
    return sum;
}

/* parameter mixing (11): theta = sum_m w_m theta_m */
static void mm_mix(mmnarx_state *s)
{
    int m, j;
    for (j = 0; j < MMNARX_N_REGRESSORS; j++) {
        s->theta[j] = 0.0;
    }
    for (m = 0; m < MMNARX_N_MODES; m++) {
        double w = s->weights[m];
        if (w != 0.0) {
            for (j = 0; j < MMNARX_N_REGRESSORS; j++) {
                s->theta[j] += w * mm_theta[m][j];
            }
        }
    }
}

static double mm_mixed_output(const mmnarx_state *s)
{
    return mm_dot(s->theta, s->values, MMNARX_N_REGRESSORS);
}

/* F = theta . values and G = theta . gains, each in mm_dot's order, side by side */
static void mm_output_and_gain(const mmnarx_state *s, double *f, double *g)
{
    double sf = -0.0, sg = -0.0;
    int j;
    for (j = 0; j < MMNARX_N_REGRESSORS; j++) {
        sf += s->theta[j] * s->values[j];
        sg += s->theta[j] * s->gains[j];
    }
    *f = sf;
    *g = sg;
}

static double mm_clamp(double v, double lo, double hi)
{
    if (v < lo) {
        v = lo;
    }
    if (v > hi) {
        v = hi;
    }
    return v;
}

static double mm_midpoint(void)
{
    return 0.5 * MM_U_MIN + 0.5 * MM_U_MAX;
}

/* projection onto the bounds; NaN to the midpoint */
static double mm_project(double u)
{
    return u != u ? mm_midpoint() : mm_clamp(u, MM_U_MIN, MM_U_MAX);
}

/* zone range of zone z of axis a: (-inf, Z_1], [Z_1, Z_2], ..., [Z_last, inf) */
static void mm_zone_range(int a, int z, double *lo, double *hi)
{
    int nb = mm_axis_zones[a] - 1;
    *lo = z == 0 ? -HUGE_VAL : mm_boundary[mm_axis_start[a] + z - 1];
    *hi = z < nb ? mm_boundary[mm_axis_start[a] + z] : HUGE_VAL;
}

/* trapezoidal salience (6) of zone z of axis a at x */
static double mm_ramp(int a, int z, double x)
{
    double lo, hi;
    mm_zone_range(a, z, &lo, &hi);
    if (x < lo) {
        return fmax(1.0 - (lo - x) / mm_buffer[a], 0.0);
    }
    if (x > hi) {
        return fmax(1.0 - (x - hi) / mm_buffer[a], 0.0);
    }
    return 1.0;
}

/* normalised salience (7) over the grid of the axes */
static void mm_salience(mmnarx_state *s)
{
    int a, m, inner = MMNARX_N_MODES;
    double sum = -0.0;
    for (m = 0; m < MMNARX_N_MODES; m++) {
        s->sbar[m] = 1.0;
    }
    for (a = 0; a < MMNARX_N_AXES; a++) {
        int zones = mm_axis_zones[a];
        inner /= zones;
        for (m = 0; m < MMNARX_N_MODES; m++) {
            s->sbar[m] *= mm_ramp(a, m / inner % zones, s->sched[a]);
        }
    }
    for (m = 0; m < MMNARX_N_MODES; m++) {
        sum += s->sbar[m];
    }
    for (m = 0; m < MMNARX_N_MODES; m++) {
        s->sbar[m] /= sum;
    }
}

/* hierarchical switching: the zone of each axis kept while within its band (the buffer) */
static void mm_select(mmnarx_state *s)
{
    int a, m, mode = 0;
    for (a = 0; a < MMNARX_N_AXES; a++) {
        double x = s->sched[a], lo, hi;
        int keep;
        mm_zone_range(a, s->zone[a], &lo, &hi);
        keep = s->switch_started && lo - mm_buffer[a] <= x && x <= hi + mm_buffer[a];
        if (!keep) {
            int i, z = 0;
            for (i = 0; i < mm_axis_zones[a] - 1; i++) {
                if (mm_boundary[mm_axis_start[a] + i] <= x) {
                    z++;
                }
            }
            s->zone[a] = z;
        }
    }
    s->switch_started = 1;
    for (a = 0; a < MMNARX_N_AXES; a++) {
        mode = mode * mm_axis_zones[a] + s->zone[a];
    }
    for (m = 0; m < MMNARX_N_MODES; m++) {
        s->sbar[m] = m == mode ? 1.0 : 0.0;
    }
}

/* online re-weighting (8): the squared one-step errors of the last MMNARX_WINDOW samples */
static void mm_reweight_push(mmnarx_state *s)
{
    int m;
    for (m = 0; m < MMNARX_N_MODES; m++) {
        double e = s->errors[m];
        double square = e * e;
        s->squares[s->next * MMNARX_N_MODES + m] = isfinite(square) ? square : HUGE_VAL;
    }
    s->next = (s->next + 1) % MMNARX_WINDOW;
    s->filled = s->filled + 1 < MMNARX_WINDOW ? s->filled + 1 : MMNARX_WINDOW;
}

static void mm_reweight_apply(mmnarx_state *s)
{
    int m, i;
    double top = -HUGE_VAL, total = 0.0;
    if (s->filled == 0) {
        for (m = 0; m < MMNARX_N_MODES; m++) {
            s->weights[m] = s->sbar[m];
        }
        return;
    }
    for (m = 0; m < MMNARX_N_MODES; m++) {
        /* a zero salience gives -inf whatever the (finite or infinite) window error */
        double sum = -0.0;
        if (s->sbar[m] == 0.0) {
            s->weights[m] = -HUGE_VAL;
            continue;
        }
        for (i = 0; i < s->filled; i++) {
            sum += s->squares[i * MMNARX_N_MODES + m];
        }
        s->weights[m] = log(s->sbar[m]) - MM_ALPHA * sqrt(sum / (double)s->filled);
    }
    for (m = 0; m < MMNARX_N_MODES; m++) {
        top = fmax(top, s->weights[m]);
    }
    if (top == -HUGE_VAL) {
        for (m = 0; m < MMNARX_N_MODES; m++) {
            s->weights[m] = s->sbar[m];
        }
        return;
    }
    for (m = 0; m < MMNARX_N_MODES; m++) {
        s->weights[m] = mm_exp(s->weights[m] - top);
        total += s->weights[m];
    }
    for (m = 0; m < MMNARX_N_MODES; m++) {
        s->weights[m] /= total;
    }
}

static void mm_compute_weights(mmnarx_state *s, const double *measurements)
{
    int a, m;
    if (!MM_HAS_PARTITION) {
        return;
    }
    for (a = 0; a < MMNARX_N_AXES; a++) {
        s->sched[a] = measurements[mm_schedule_position[a]];
    }
    if (MM_HIERARCHICAL) {
        mm_select(s);
    } else {
        mm_salience(s);
    }
    if (MM_ADAPT) {
        mm_reweight_apply(s);
    } else {
        for (m = 0; m < MMNARX_N_MODES; m++) {
            s->weights[m] = s->sbar[m];
        }
    }
}

/* ---- nonlinear PID (13) with conditional integration ---- */
enum { MM_SAT_NONE = 0, MM_SAT_UPPER = 1, MM_SAT_LOWER = 2 };

static double mm_pid(mmnarx_state *s, double e, int sat)
{
    int winds_up = 0;
    double integral, previous, sign, u;
    if (!isfinite(e)) {
        return s->pid_output;
    }
    if (sat == MM_SAT_UPPER) {
        winds_up = MM_K2 * e > 0.0;
    } else if (sat == MM_SAT_LOWER) {
        winds_up = MM_K2 * e < 0.0;
    }
    integral = winds_up ? s->pid_integral : s->pid_integral + e;
    previous = s->pid_started ? s->pid_error : e;
    sign = e > 0.0 ? 1.0 : (e < 0.0 ? -1.0 : 0.0);
    u = MM_K1 * e + MM_K2 * integral + MM_K3 * (e - previous) + MM_K4 * sign + MM_K5 * e * e * e;
    if (!isfinite(u) || !isfinite(integral)) {
        return s->pid_output;
    }
    s->pid_integral = integral;
    s->pid_error = e;
    s->pid_started = 1;
    s->pid_output = u;
    return u;
}

/* ---- anti-windup (14)-(18) ---- */
static double mm_saturate(double x)
{
    return mm_clamp(x, -mm_f64_max, mm_f64_max);
}

/* the barrier's two terms, e^{-beta (t - u_min)} and e^{-beta (u_max - t)} */
static void mm_barrier(double t, double *a, double *b)
{
    *a = mm_exp(-MM_BETA * (t - MM_U_MIN));
    *b = mm_exp(-MM_BETA * (MM_U_MAX - t));
}

/* Q'(t) from the barrier's terms a, b at t */
static double mm_slope(double t, double a, double b, double f, double g, double target)
{
    double g_delta = g == 0.0 ? 0.0 : g * (f + g * t - target);
    return mm_saturate(g_delta + mm_saturate(MM_BETA * (b - a)));
}

static double mm_gradient(double t, double f, double g, double target)
{
    double a, b;
    mm_barrier(t, &a, &b);
    return mm_slope(t, a, b, f, g, target);
}

static int mm_usable(double f, double g, double target)
{
    return isfinite(f) && isfinite(g) && isfinite(target);
}

/* the paper's projected gradient (18) */
static double mm_projected_gradient(double theta0, double f, double g, double target)
{
    double theta = mm_project(theta0);
    int i;
    if (!mm_usable(f, g, target)) {
        return theta;
    }
    for (i = 0; i < MM_STEPS; i++) {
        double next = theta - MM_GAMMA * mm_gradient(theta, f, g, target);
        if (next != next) {
            break;
        }
        theta = mm_project(next);
    }
    return theta;
}

/* safeguarded Newton iteration on (16) */
static double mm_newton(double theta0, double f, double g, double target)
{
    double theta = mm_project(theta0);
    double lo = MM_U_MIN, hi = MM_U_MAX, g_lo, g_hi, last_step;
    int i;
    if (!mm_usable(f, g, target)) {
        return theta;
    }
    g_lo = mm_gradient(lo, f, g, target);
    g_hi = mm_gradient(hi, f, g, target);
    if (g_lo != g_lo || g_hi != g_hi) {
        return theta;
    }
    if (g_lo >= 0.0) {
        return lo;
    }
    if (g_hi <= 0.0) {
        return hi;
    }
    last_step = hi - lo;
    for (i = 0; i < MM_STEPS; i++) {
        /* the barrier's two exponentials once for both Q' and Q'' */
        double a, b, slope, step, candidate, next;
        mm_barrier(theta, &a, &b);
        slope = mm_slope(theta, a, b, f, g, target);
        if (slope != slope || slope == 0.0) {
            break;
        }
        if (slope < 0.0) {
            lo = theta;
        } else {
            hi = theta;
        }
        step = slope / (g * g + mm_saturate(MM_BETA * MM_BETA * (a + b)));
        candidate = theta - step;
        if (fabs(step) <= MM_TOLERANCE) {
            theta = mm_project(candidate);
            break;
        }
        if (candidate > lo && candidate < hi && 2.0 * fabs(step) <= fabs(last_step)) {
            next = candidate;
        } else {
            next = 0.5 * lo + 0.5 * hi;
        }
        if (next == theta) {
            break;
        }
        last_step = next - theta;
        theta = next;
    }
    return theta;
}

static double mm_solve(double previous_u, double f, double g, double target)
{
    if (MM_NEWTON) {
        return mm_newton(previous_u, f, g, target);
    }
    return mm_projected_gradient(previous_u, f, g, target);
}

/* ---- the step ---- */

/* the model's steady control for the current output and inputs, starting the control history */
static double mm_output_with_steady_control(mmnarx_state *s, double u)
{
    mm_fill(s, 1, u);
    mm_refresh_terms(s, 1);
    mm_evaluate(s, 0);
    return mm_mixed_output(s);
}

static double mm_steady_control(mmnarx_state *s)
{
    double y0 = mm_output_with_steady_control(s, 0.0);
    double y1 = mm_output_with_steady_control(s, 1.0);
    double y = mm_at(s, 0, 0);
    double gain = y1 - y0;
    double u;
    if (fabs(gain) > MM_MIN_GAIN && isfinite((y - y0) / gain)) {
        u = mm_project((y - y0) / gain);
    } else {
        u = mm_midpoint();
    }
    mm_fill(s, 1, u);
    mm_refresh_terms(s, 1);
    return u;
}

/* the reference at k + off: the preview r[0..n) ahead (held at its last value), r_past behind */
static double mm_reference(const mmnarx_state *s, const double *r, int n, int off, double missing)
{
    if (off >= 0) {
        int i = off < n - 1 ? off : n - 1;
        return i >= 0 ? r[i] : missing;
    }
    return -off < MMNARX_N_A + 1 ? s->r_past[-off] : missing;
}

static void mm_over_horizon(mmnarx_state *s, const double *r, int n, double d, double *f,
                            double *g, double *target)
{
    int end = MM_NK + MM_HORIZON, pass, h, i, j;
    double v0 = s->last_u, dv = 0.01 * (MM_U_MAX - MM_U_MIN), out[2];
    for (pass = 0; pass < 2; pass++) {
        double v = pass == 0 ? v0 : v0 + dv;
        for (h = MM_NK; h <= end; h++) {
            mm_evaluate_held(s, h, v);
            mm_set(s, 0, h, mm_mixed_output(s) + d);
        }
        out[pass] = mm_at(s, 0, end);
    }
    *g = (out[1] - out[0]) / dv;
    *f = out[0] - *g * v0;
    for (i = 0; i < MMNARX_N_A; i++) {
        int off = MM_NK - MMNARX_N_A + i;
        s->eps[i] = mm_at(s, 0, off) - mm_reference(s, r, n, off, 0.0);
    }
    for (j = MMNARX_N_A; j < MMNARX_N_EPS; j++) {
        double sum = -0.0;
        for (i = 0; i < MMNARX_N_A; i++) {
            sum += mm_a[i] * s->eps[j - 1 - i];
        }
        s->eps[j] = sum;
    }
    *target = mm_reference(s, r, n, end, 0.0) + s->eps[MMNARX_N_EPS - 1];
}

static int mm_finite_at(const double *measurements, int pos)
{
    return isfinite(measurements[pos]);
}

static double mm_hold(mmnarx_state *s)
{
    return s->last_u;
}

void mmnarx_init(mmnarx_state *s)
{
    int sig, i, m;
    for (sig = 0; sig < MMNARX_N_SIGNALS; sig++) {
        for (i = 0; i < MMNARX_DEPTH; i++) {
            s->past[sig][i] = 0.0;
        }
    }
    for (i = 0; i < MMNARX_AHEAD; i++) {
        s->future[i] = 0.0;
    }
    for (m = 0; m < MMNARX_TERMS_ALLOC; m++) {
        for (i = 0; i < MMNARX_DEPTH; i++) {
            s->terms[m][i] = 0.0;
        }
    }
    for (i = 0; i < MMNARX_N_A + 1; i++) {
        s->r_past[i] = 0.0;
    }
    for (i = 0; i < MMNARX_N_EPS; i++) {
        s->eps[i] = 0.0;
    }
    for (i = 0; i < MMNARX_AXES_ALLOC; i++) {
        s->sched[i] = 0.0;
        s->zone[i] = 0;
    }
    for (i = 0; i < MMNARX_WINDOW * MMNARX_N_MODES; i++) {
        s->squares[i] = 0.0;
    }
    for (m = 0; m < MMNARX_N_MODES; m++) {
        s->sbar[m] = 0.0;
        s->weights[m] = MMNARX_N_MODES == 1 ? 1.0 : 0.0;
        s->errors[m] = 0.0;
    }
    for (i = 0; i < MMNARX_N_REGRESSORS; i++) {
        s->theta[i] = 0.0;
        s->values[i] = 0.0;
        s->gains[i] = 0.0;
    }
    s->started = 0;
    s->last_u = mm_midpoint();
    s->last_sat = MM_SAT_NONE;
    s->disturbance = 0.0;
    s->last_error = 0.0;
    s->nonfinite = 0;
    s->weak_gain = 0;
    s->fallback_steps = 0;
    s->pid_integral = 0.0;
    s->pid_error = 0.0;
    s->pid_started = 0;
    s->pid_output = 0.0;
    s->switch_started = 0;
    s->next = 0;
    s->filled = 0;
}

double mmnarx_step_preview(mmnarx_state *s, const double *measurements, const double *r, int n)
{
    int sig, a, h, i, needed_finite = 1, invertible, sat;
    double r_now = n >= 1 ? r[0] : NAN;
    double y_measured, y, d, f, g, target, e, de, fb, u, wanted;
    for (sig = 0; sig < MMNARX_N_SIGNALS; sig++) {
        if (sig != 1 && !mm_finite_at(measurements, mm_signal_position[sig])) {
            needed_finite = 0;
        }
    }
    for (a = 0; a < MMNARX_N_AXES; a++) {
        if (!mm_finite_at(measurements, mm_schedule_position[a])) {
            needed_finite = 0;
        }
    }
    if (!s->started && (!needed_finite || !isfinite(r_now))) {
        s->nonfinite++;
        return mm_hold(s);
    }
    /* 1. history: the measurements at k, the control sent at k-1 */
    if (s->started) {
        double oldest = s->r_past[MMNARX_N_A];
        mm_shift(s);
        mm_set(s, 1, -1, s->last_u);
        for (i = MMNARX_N_A; i > 0; i--) {
            s->r_past[i] = s->r_past[i - 1];
        }
        s->r_past[0] = oldest;
    }
    for (sig = 0; sig < MMNARX_N_SIGNALS; sig++) {
        int pos = mm_signal_position[sig];
        double value;
        if (sig == 1) {
            continue;
        }
        value = mm_clamp(measurements[pos], mm_range_min[sig], mm_range_max[sig]);
        if (!s->started) {
            mm_fill(s, sig, value);
        } else if (mm_finite_at(measurements, pos)) {
            mm_set(s, sig, 0, value);
        } else {
            mm_set(s, sig, 0, mm_at(s, sig, -1));
        }
    }
    /* the terms the values just written change, the older ones shifted along */
    mm_refresh_terms(s, !s->started);
    if (!needed_finite || !isfinite(r_now)) {
        s->r_past[0] = s->r_past[1];
        s->nonfinite++;
        return mm_hold(s);
    }
    s->r_past[0] = r_now;
    y_measured = measurements[mm_signal_position[0]];
    y = mm_at(s, 0, 0);
    if (!s->started) {
        mm_compute_weights(s, measurements);
        mm_mix(s);
        s->last_u = mm_steady_control(s);
        for (i = 0; i < MMNARX_N_A + 1; i++) {
            s->r_past[i] = r_now;
        }
        s->last_error = r_now - y_measured;
        s->started = 1;
    }
    /* 2. one-step predictions, re-weighting (8), weights, mixing (11) */
    mm_evaluate(s, 0);
    if (MM_ADAPT) {
        mm_mode_errors(s, y);
        mm_reweight_push(s);
    }
    mm_compute_weights(s, measurements);
    mm_mix(s);
    /* 3. disturbance estimate, low-pass filtered */
    s->disturbance = MM_RHO * s->disturbance + (1.0 - MM_RHO) * (y - mm_mixed_output(s));
    d = s->disturbance;
    /* 4. predicted outputs up to k+nk-1, then F and G at k+nk (10) */
    for (h = 1; h < MM_NK; h++) {
        mm_evaluate(s, h);
        mm_set(s, 0, h, mm_mixed_output(s) + d);
    }
    mm_evaluate(s, MM_NK);
    mm_output_and_gain(s, &f, &g);
    f += d;
    /* 5. target: the designed error dynamics, then the PID in output units */
    target = mm_reference(s, r, n, MM_NK, r_now);
    for (i = 0; i < MMNARX_N_A; i++) {
        int off = MM_NK - 1 - i;
        target += mm_a[i] * (mm_at(s, 0, off) - mm_reference(s, r, n, off, r_now));
    }
    if (MM_HORIZON > 0) {
        mm_over_horizon(s, r, n, d, &f, &g, &target);
    }
    e = r_now - y_measured;
    de = e - s->last_error;
    s->last_error = e;
    invertible = fabs(g) > MM_MIN_GAIN && isfinite(f) && isfinite(target);
    if (MM_FALLBACK) {
        double toward = e * MM_FALLBACK_SIGN;
        double u_inv = mm_project((target - f) / g);
        int at_limit = toward > 0.0 ? u_inv >= MM_U_MAX : u_inv <= MM_U_MIN;
        int outside = (y_measured > mm_range_max[0] || y_measured < mm_range_min[0])
                      && (u_inv - s->last_u) * toward <= 0.0 && !at_limit;
        if (outside || !invertible) {
            double held = s->last_u;
            s->fallback_steps++;
            u = mm_project(held + (MM_FALLBACK_KP * de + MM_FALLBACK_KI * e));
            s->last_sat = MM_SAT_NONE;
            s->last_u = u;
            return u;
        }
    }
    sat = s->last_sat;
    if (g < 0.0 && sat == MM_SAT_UPPER) {
        sat = MM_SAT_LOWER;
    } else if (g < 0.0 && sat == MM_SAT_LOWER) {
        sat = MM_SAT_UPPER;
    }
    fb = mm_pid(s, e, sat);
    target = mm_clamp(target + fb, mm_range_min[0], mm_range_max[0]);
    /* 6. inversion with anti-windup */
    if (!invertible) {
        s->weak_gain++;
        return mm_hold(s);
    }
    u = mm_solve(s->last_u, f, g, target);
    wanted = (target - f) / g;
    if (wanted > MM_U_MAX) {
        s->last_sat = MM_SAT_UPPER;
    } else if (wanted < MM_U_MIN) {
        s->last_sat = MM_SAT_LOWER;
    } else {
        s->last_sat = MM_SAT_NONE;
    }
    s->last_u = u;
    return u;
}

double mmnarx_step(mmnarx_state *s, const double *measurements, double r)
{
    return mmnarx_step_preview(s, measurements, &r, 1);
}
