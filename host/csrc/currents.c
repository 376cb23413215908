/* One source's samples -> the step each takes effect at, and the receptors' input currents
 * (host/encoders/hand.py's sample_steps and currents.py, whose numpy statements this code
 * follows operation for operation: float64 throughout, currents rounded once to float32;
 * built with -ffp-contract=off so no multiply and add fuse).
 *
 *   step    ceil((t - t0) 1000 / dt - 1e-9); NaN or out of the int64 range: INT64_MIN
 *           (what numpy's astype gives on x86-64); a step before current_step is late and
 *           takes current_step
 *
 *   SA      gain * fabs(x) + bias
 *   RA      dt = max(t - t_prev, T_s) (NaN stays NaN, as np.maximum);
 *           rate = dt > 0 ? fabs(x - x_prev) * (1 / dt) : 0;  gain * rate
 *           (t_prev, x_prev): the source's previous sample, or the sample itself for the
 *           first one (rate 0)
 *   thermo  q = t_max - x;  x >= t_max ? i_max : i_max * exp64((-0.5 * (q * q)) / sigma2)
 *
 * exp64 is exp64.py's: its constants come from there at run time (NH_EXP_* below index
 * them), so they have one definition. */

#include <math.h>
#include <stdint.h>
#include <string.h>

#include "receptors.h"

enum { NH_EXP_INV_LN2, NH_EXP_LN2_HI, NH_EXP_LN2_LO, NH_EXP_LOW, NH_EXP_HIGH, NH_EXP_C0 };

/* exp64.py's exp: k = rint(x / ln 2), r = (x - k LN2_HI) - k LN2_LO, Horner from the
 * highest coefficient, times 2^k (exact: 2^k is a normal number for x in [LOW, HIGH]). */
static double nh_exp64(double x, const double *e, int32_t degree) {
    if (x != x) return x;
    if (x < e[NH_EXP_LOW]) return 0.0;
    if (x > e[NH_EXP_HIGH]) return HUGE_VAL;
    double k = rint(x * e[NH_EXP_INV_LN2]);
    double r = (x - k * e[NH_EXP_LN2_HI]) - k * e[NH_EXP_LN2_LO];
    double p = e[NH_EXP_C0 + degree];
    for (int32_t j = degree - 1; j >= 0; j--) p = p * r + e[NH_EXP_C0 + j];
    return ldexp(p, (int)k);
}

int64_t nh_sample_steps(int64_t n, const double *times, double t0_s, double dt_ms,
                        int64_t current_step, int64_t *out) {
    int64_t late = 0;
    for (int64_t k = 0; k < n; k++) {
        double ms = (times[k] - t0_s) * 1000.0;
        double x = ceil((dt_ms == 1.0 ? ms : ms / dt_ms) - 1e-9);
        int64_t step = x >= -9223372036854775808.0 && x < 9223372036854775808.0 ? (int64_t)x
                                                                                 : INT64_MIN;
        late += step < current_step;
        out[k] = step < current_step ? current_step : step;
    }
    return late;
}

void nh_currents(int64_t n, const double *times, const double *values, int32_t n_channels,
                 int32_t n_neurons, const int32_t *kind, const int32_t *column,
                 const double *gain, const double *bias, double min_interval, double t_max,
                 double sigma2, double i_max, const double *exp_constants, int32_t exp_degree,
                 double *previous, int32_t *has_previous, float *out) {
    if (n <= 0) return;
    const double *x_before = *has_previous ? previous + 1 : values;
    double t_before = *has_previous ? previous[0] : times[0];
    for (int64_t k = 0; k < n; k++) {
        const double *x = values + k * n_channels;
        double dt = times[k] - t_before;
        if (!(dt != dt) && !(dt >= min_interval)) dt = min_interval;
        const double per_s = dt > 0 ? 1.0 / dt : 0.0;
        float *row = out + k * n_neurons;
        for (int32_t i = 0; i < n_neurons; i++) {
            const double xi = x[column[i]];
            double current;
            if (kind[i] == NH_SA) {
                current = gain[i] * fabs(xi) + bias[i];
            } else if (kind[i] == NH_RA) {
                current = gain[i] * (dt > 0 ? fabs(xi - x_before[column[i]]) * per_s : 0.0);
            } else {
                const double q = t_max - xi;
                const double below = i_max * nh_exp64((-0.5 * (q * q)) / sigma2,
                                                       exp_constants, exp_degree);
                current = xi >= t_max ? i_max : below;
            }
            row[i] = (float)current;
        }
        x_before = x;
        t_before = times[k];
    }
    previous[0] = times[n - 1];
    memcpy(previous + 1, values + (n - 1) * n_channels, (size_t)n_channels * sizeof(double));
    *has_previous = 1;
}
