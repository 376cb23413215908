/* The receptor extension's C interface (neurohand._receptors), shared by its units:
 * receptors.c (the Izhikevich kernel and the differentiator neuron) and currents.c (a
 * source's samples -> input currents). receptors_build.py hands these declarations to cffi
 * as they are, apart from the include guard and the includes. */

#ifndef NH_RECEPTORS_H
#define NH_RECEPTORS_H

#include <stdint.h>

/* receptor kinds of nh_currents (cffi gives them to host/encoders/hand.py) */
#define NH_SA 0
#define NH_RA 1
#define NH_THERMO 2

int64_t nh_izh_run(int32_t n, float *v, float *u, float *current, const float *decay,
                   const float *gain, const float *c, const float *d, const float *v_peak,
                   float h, float hk004, float k1, int64_t n_steps, const int64_t *ev_step,
                   const int32_t *ev_first, const int32_t *ev_count, const float *ev_values,
                   int64_t n_events, int64_t *spike_step, int32_t *spike_neuron,
                   int64_t capacity, int64_t *steps_done, int64_t *events_done,
                   uint8_t *masks, float *drive);

int64_t nh_differentiator(const double *times, int64_t n_in, double w_fast, double w_slow,
                          double tau_fast, double tau_slow, double threshold, double *state,
                          double *out_times);

/* The steps of n samples at times (seconds) for an encoder with steps of dt_ms from t0_s
 * whose next step is current_step (late samples take it): returns how many were late. */
int64_t nh_sample_steps(int64_t n, const double *times, double t0_s, double dt_ms,
                        int64_t current_step, int64_t *out);

/* The currents of n samples (times (n,), values (n x n_channels) row-major) into out
 * (n x n_neurons): neuron i is of kind[i] on channel column[i] with gain[i] and bias[i]
 * (added to an SA neuron's current; the other kinds ignore it). previous is
 * (t, x[0..n_channels)) of the source's last sample, valid where *has_previous; both are
 * updated. exp_constants: exp64.py's INV_LN2, LN2_HI, LN2_LO, LOW, HIGH and its
 * exp_degree + 1 coefficients. */
void nh_currents(int64_t n, const double *times, const double *values, int32_t n_channels,
                 int32_t n_neurons, const int32_t *kind, const int32_t *column,
                 const double *gain, const double *bias, double min_interval, double t_max,
                 double sigma2, double i_max, const double *exp_constants, int32_t exp_degree,
                 double *previous, int32_t *has_previous, float *out);

#endif
