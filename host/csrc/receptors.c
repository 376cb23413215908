/* Receptor neurons of the host: Izhikevich (2003) neurons with held input currents, and the
 * differentiator neuron of the material task. The equations and their order are stated in
 * host/encoders/izhikevich.py and host/encoders/differentiator.py, whose numpy references
 * this code must match bit for bit: float32 state, the same operations in the same order,
 * no contraction into fused multiply-adds (built with -ffp-contract=off). */

#include <math.h>
#include <stdint.h>
#include <string.h>

#include "receptors.h"

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#include <immintrin.h>
#define NH_HAVE_AVX2_PATH 1
#endif

/* One step of one neuron, the statement of the arithmetic every kernel here follows
 * (izhikevich.py's docstring). Returns whether it fired at this step. */
static inline int32_t izh_neuron(float *v, float *u, float drive, float c, float d,
                                 float v_peak, float decay, float gain, float h, float hk004,
                                 float k1) {
    float vi = *v, ui = *u;
    int32_t f = vi >= v_peak;
    if (f) vi = c;
    ui = ui + (f ? d : 0.0f); /* the vector kernels add d masked by the spike: + 0 elsewhere */
    float hw = h * (drive - ui); /* u is the same in both half steps */
    vi = (hk004 * vi + k1) * vi + hw;
    vi = (hk004 * vi + k1) * vi + hw;
    *u = decay * ui + gain * vi;
    *v = vi;
    return f;
}

/* One step of the neurons [0, n), n a multiple of 8. drive = I + 140, held with I;
 * hk004 = h 0.04, k1 = 1 + h 5 with h = dt / 2; decay = 1 - dt a and gain = dt a b per neuron.
 * masks[k] gets bit j set when neuron 8 k + j fires at this step. Returns whether any fired.
 * The portable version is the statement; the AVX2 one does the same operations on 8
 * neurons at once (no fused multiply-add, so the results are the same bits). */
static int32_t izh_step(int32_t n, float *restrict v, float *restrict u,
                        const float *restrict drive, const float *restrict decay,
                        const float *restrict gain, const float *restrict c,
                        const float *restrict d, const float *restrict v_peak, float h,
                        float hk004, float k1, uint8_t *restrict masks) {
    int32_t any = 0;
    for (int32_t i = 0; i < n; i++) {
        int32_t f = izh_neuron(v + i, u + i, drive[i], c[i], d[i], v_peak[i], decay[i], gain[i],
                               h, hk004, k1);
        if ((i & 7) == 0) masks[i >> 3] = 0;
        masks[i >> 3] |= (uint8_t)(f << (i & 7));
        any |= f;
    }
    return any;
}

#ifdef NH_HAVE_AVX2_PATH
__attribute__((target("avx2")))
static int32_t izh_step_avx2(int32_t n, float *restrict v, float *restrict u,
                             const float *restrict drive, const float *restrict decay,
                             const float *restrict gain, const float *restrict c,
                             const float *restrict d, const float *restrict v_peak, float h,
                             float hk004, float k1, uint8_t *restrict masks) {
    const __m256 vh = _mm256_set1_ps(h), k4 = _mm256_set1_ps(hk004), k1v = _mm256_set1_ps(k1);
    int32_t any = 0;
    for (int32_t i = 0; i < n; i += 8) {
        __m256 vi = _mm256_loadu_ps(v + i), ui = _mm256_loadu_ps(u + i);
        __m256 fire = _mm256_cmp_ps(vi, _mm256_loadu_ps(v_peak + i), _CMP_GE_OQ);
        vi = _mm256_blendv_ps(vi, _mm256_loadu_ps(c + i), fire);
        ui = _mm256_add_ps(ui, _mm256_and_ps(fire, _mm256_loadu_ps(d + i)));
        __m256 hw = _mm256_mul_ps(vh, _mm256_sub_ps(_mm256_loadu_ps(drive + i), ui));
        vi = _mm256_add_ps(_mm256_mul_ps(_mm256_add_ps(_mm256_mul_ps(k4, vi), k1v), vi), hw);
        vi = _mm256_add_ps(_mm256_mul_ps(_mm256_add_ps(_mm256_mul_ps(k4, vi), k1v), vi), hw);
        ui = _mm256_add_ps(_mm256_mul_ps(_mm256_loadu_ps(decay + i), ui),
                           _mm256_mul_ps(_mm256_loadu_ps(gain + i), vi));
        _mm256_storeu_ps(v + i, vi);
        _mm256_storeu_ps(u + i, ui);
        int32_t mask = _mm256_movemask_ps(fire);
        masks[i >> 3] = (uint8_t)mask;
        any |= mask;
    }
    return any;
}
#endif

static void set_drive(float *restrict drive, const float *restrict current, int64_t n) {
    for (int64_t i = 0; i < n; i++) drive[i] = current[i] + 140.0f;
}

/* Advance n neurons (n a multiple of 8) by up to n_steps steps.
 *
 * current[i] is neuron i's input, held until an event changes it. Event m sets
 * current[ev_first[m] .. + ev_count[m]) to the next ev_count[m] entries of ev_values at the
 * start of step ev_step[m] (relative to this call; events sorted by step; steps before 0
 * apply at once). Spikes go to (spike_step, spike_neuron) in step order; the run stops
 * early, before a step that could overflow `capacity`. Returns the number of spikes (-1 if
 * n is not a multiple of 8) and sets *steps_done and *events_done. The constants (h,
 * hk004, k1, decay, gain) are those of izhikevich.py, rounded to float32 there. masks:
 * scratch of n / 8 bytes; drive: scratch of n floats. Callers pad n with neurons that get
 * no input: they rest and never fire. */
int64_t nh_izh_run(int32_t n, float *v, float *u, float *current,
                   const float *decay, const float *gain, const float *c, const float *d,
                   const float *v_peak, float h, float hk004, float k1, int64_t n_steps,
                   const int64_t *ev_step, const int32_t *ev_first, const int32_t *ev_count,
                   const float *ev_values, int64_t n_events,
                   int64_t *spike_step, int32_t *spike_neuron, int64_t capacity,
                   int64_t *steps_done, int64_t *events_done, uint8_t *masks,
                   float *drive) {
    if (n % 8) return -1;
    int32_t (*step_fn)(int32_t, float *, float *, const float *, const float *, const float *,
                       const float *, const float *, const float *, float, float, float,
                       uint8_t *) = izh_step;
#ifdef NH_HAVE_AVX2_PATH
    if (__builtin_cpu_supports("avx2")) step_fn = izh_step_avx2;
#endif
    int64_t m = 0, value_at = 0, count = 0, step;
    set_drive(drive, current, n);
    for (step = 0; step < n_steps; step++) {
        if (capacity - count < n) break;
        while (m < n_events && ev_step[m] <= step) {
            float *at = current + ev_first[m];
            memcpy(at, ev_values + value_at, (size_t)ev_count[m] * sizeof(float));
            set_drive(drive + ev_first[m], at, ev_count[m]);
            value_at += ev_count[m];
            m++;
        }
        if (step_fn(n, v, u, drive, decay, gain, c, d, v_peak, h, hk004, k1, masks)) {
            for (int32_t k = 0; k < n / 8; k++) {
                uint32_t mask = masks[k];
                if (!mask) continue;
                /* branch-free within the block: a store per neuron, kept where it fired */
                for (int32_t j = 0; j < 8; j++) {
                    spike_step[count] = step;
                    spike_neuron[count] = 8 * k + j;
                    count += (mask >> j) & 1;
                }
            }
        }
    }
    /* events due at the step where the run stopped stay for the next call */
    *steps_done = step;
    *events_done = m;
    return count;
}

/* The differentiator neuron, event driven: between input spikes both variables decay
 * exactly (v *= exp(-dt / tau)); at an input spike both jump by their weights, and when
 * v_fast - v_slow >= threshold it fires and both reset to 0. The difference cannot reach
 * the threshold between input spikes (see differentiator.py), so checking at inputs is
 * exact. times: input spike times in ms, sorted. state: {v_fast, v_slow, t_last}. Returns
 * the number of output spikes written to out_times (at most n_in). */
int64_t nh_differentiator(const double *times, int64_t n_in, double w_fast, double w_slow,
                          double tau_fast, double tau_slow, double threshold, double *state,
                          double *out_times) {
    double v_fast = state[0], v_slow = state[1], t_last = state[2];
    int64_t n_out = 0;
    for (int64_t k = 0; k < n_in; k++) {
        double elapsed = times[k] - t_last;
        v_fast = v_fast * exp(-elapsed / tau_fast) + w_fast;
        v_slow = v_slow * exp(-elapsed / tau_slow) + w_slow;
        t_last = times[k];
        if (v_fast - v_slow >= threshold) {
            out_times[n_out++] = times[k];
            v_fast = 0.0;
            v_slow = 0.0;
        }
    }
    state[0] = v_fast;
    state[1] = v_slow;
    state[2] = t_last;
    return n_out;
}
