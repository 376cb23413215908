/* The streaming core of the hand encoder (host/encoders/hand.py): sensor samples in, spikes
 * out, in two calls a chunk.
 *
 *   nh_hand_push   one source's samples: their steps (a step before the encoder's next step
 *                  is a late sample, set to that step) and a copy of them, for the next run
 *   nh_hand_run    the steps [start, start + n_steps): the samples pushed since the last run
 *                  become float32 input currents (below), queued by step; those due take
 *                  effect as held inputs; the neurons step (the operations of izhikevich.py,
 *                  as in nh_izh_run above); each block of neurons keeps its spikes
 *   nh_hand_take   the spikes of the last run, merged in (step, neuron) order
 *
 * Currents, per sample, in float64, rounded once to float32 (as numpy's astype): the float
 * operations of currents.py, one for one:
 *   SA      gain * fabs(x)
 *   RA      dt = t - t_prev; dt = max(dt, T_s) (NaN stays NaN, like np.maximum);
 *           rate = dt > 0 ? fabs(x - x_prev) * (1 / dt) : 0;  gain * rate
 *           (t_prev, x_prev) is the source's previous sample, or the sample itself for the
 *           first one: rate 0
 *   thermo  q = t_max - x;  x >= t_max ? i_max : i_max * exp((-0.5 * (q * q)) / sigma2)
 *           exp is exp64.py's, which both sides compute by the same operations
 * and the step of a sample: ceil((t - t0) * 1000 / dt - 1e-9) in float64, as numpy. A
 * source's currents are computed in push order (each sample needs the one before); its queue
 * is then kept stably sorted by step, so samples that fall on one step take effect in push
 * order: the last one holds.
 *
 * Neurons run in blocks of 1 to 4 vectors of 8 (8 to 32 neurons), each block over all the
 * steps of a run with its state in registers: neurons do not interact, and only the samples
 * of the sources that overlap a block touch it. The blocks form two halves. With the worker
 * thread (nh_hand_start_worker), a long run computes the currents of the sources that start
 * in the second half and steps the second half's blocks there, the rest in the calling
 * thread. The spikes do not depend on it: each value is computed by the same operations
 * whichever thread computes it, and the blocks' spikes are merged in a fixed order. */

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#if !defined(_WIN32)
#include <pthread.h>
#include <unistd.h>
#include <time.h>
#define NH_HAVE_THREADS 1
#endif

#define NH_SA 0
#define NH_RA 1
#define NH_THERMO 2
#define NH_BLOCK_VECTORS 4 /* the most vectors of 8 neurons a block keeps in registers */
#define NH_BLOCK_NEURONS (8 * NH_BLOCK_VECTORS)
#define NH_NO_STEP INT64_MAX
#ifndef NH_HALF
/* the first thread's vectors: the smaller half, as the first sources' currents are its own
 * (in the paper's layout, the fingertip's, the most) */
#define NH_HALF(vectors) ((vectors) / 2)
#endif
#define NH_PAD NH_BLOCK_NEURONS /* floats before and after a queue's currents */
#define NH_RATE_CHUNK 64        /* samples whose RA rates are computed together */

typedef struct {
    int32_t first, n, n_channels; /* neurons [first, first + n); values per sample */
    double min_interval;          /* T_s, seconds */
    /* the neurons grouped by receptor, SA then RA then thermo: n_sa, n_ra, the rest thermo;
     * for each, its input channel */
    int32_t n_sa, n_ra;
    int32_t *column;
    int32_t ra_lo, ra_hi;         /* the RA neurons' channels lie in [ra_lo, ra_hi) */
    int32_t has_previous;
    double t_previous;
    double *x_previous;           /* n_channels */
    /* a sample's inputs, per channel: |x|, the RA rate and the thermoreceptor current, in a
     * table of 3 x n_channels; neuron i's current is pick_gain[i] x table[pick[i]] */
    int32_t *pick;
    double *pick_gain;
    double *table;                /* scratch: NH_RATE_CHUNK tables */
    double *tuning;               /* scratch: NH_RATE_CHUNK x thermoreceptors */
    int64_t *q_step;              /* queue: absolute step of each sample, sorted (stable) */
    float *q_current;             /* and its currents, n per sample (q_base + NH_PAD) */
    float *q_base;                /* NH_PAD floats either side: see nh_block_run_avx2_b */
    int64_t q_len, q_cap;
    int64_t due;                  /* during a run: the first q_len entries with step < end */
    /* samples pushed since the last run, in push order: their steps, times and values */
    int64_t *r_step;
    double *r_time, *r_value;
    int64_t r_len, r_cap;
    int32_t owner;                /* the thread that turns them into currents: 0 or 1 */
    int64_t ready;                /* the run whose currents are queued (the other thread waits) */
} nh_source;

typedef struct {
    int32_t lo, hi;     /* neurons [lo, hi), hi - lo = 8, 16, 24 or 32 */
    int32_t n_sources;  /* the sources that overlap it */
    int32_t *sources;
    int32_t *lanes;     /* per overlapping source, NH_BLOCK_NEURONS lanes: -1 where it is */
    int64_t *spike_step;
    int32_t *spike_neuron;
    int64_t n_spikes, cap;
    int32_t failed;     /* out of memory during the run */
} __attribute__((aligned(64))) nh_block; /* blocks of the two threads share no cache line */

typedef struct nh_hand nh_hand;

#ifdef NH_HAVE_THREADS
typedef struct {
    pthread_t thread;
    pthread_mutex_t mu;
    pthread_cond_t wake, finished;
    int64_t posted, completed; /* job numbers; read without the lock while spinning */
    int32_t quit, started, failed;
    pid_t pid;                 /* of the process that started it (a fork has no worker) */
} nh_worker;
#endif

struct nh_hand {
    int32_t n; /* neurons, padded to a multiple of 8 */
    float *v, *u, *current;
    const float *decay, *gain, *c, *d, *v_peak;
    float h, hk004, k1;
    double t0, dt, t_max, sigma2, i_max;
    int32_t n_sources;
    nh_source *sources;
    int32_t n_blocks, split; /* blocks [0, split) and [split, n_blocks) are the halves */
    nh_block *blocks;
    int64_t run_start, run_end;
    int32_t two_threads_min; /* steps x vectors from which a run uses two threads */
    int64_t *take_at;        /* scratch of nh_hand_take */
    int64_t take_cap;
#ifdef NH_HAVE_THREADS
    nh_worker worker;
#endif
};

static int32_t nh_portable_only = 0; /* tests: run the portable code even where AVX2 is */

void nh_hand_force_portable(int32_t on) { nh_portable_only = on; }

static int nh_use_avx2(void) {
#ifdef NH_HAVE_AVX2_PATH
    return !nh_portable_only && __builtin_cpu_supports("avx2");
#else
    return 0;
#endif
}

/* ---- currents ------------------------------------------------------------------------ */

/* exp64.py's exp, operation for operation (its constants come from there: receptors_build.py
 * puts them before this file). nh_exp_many runs it over an array, 4 values at a time where
 * AVX2 is: the same operations on each value, so the same bits. */
static inline double nh_exp(double x) {
    if (x != x) return x;
    if (x < NH_EXP_LOW) return 0.0;
    if (x > NH_EXP_HIGH) return HUGE_VAL;
    double k = rint(x * NH_EXP_INV_LN2);
    double r = (x - k * NH_EXP_LN2_HI) - k * NH_EXP_LN2_LO;
    double p = NH_EXP_COEFFICIENTS[NH_EXP_DEGREE];
    for (int j = NH_EXP_DEGREE - 1; j >= 0; j--) p = p * r + NH_EXP_COEFFICIENTS[j];
    union {
        uint64_t i;
        double d;
    } scale = {(uint64_t)((int64_t)k + 1023) << 52};
    return p * scale.d;
}

static void nh_exp_many_portable(double *x, int64_t n) {
    for (int64_t i = 0; i < n; i++) x[i] = nh_exp(x[i]);
}

#ifdef NH_HAVE_AVX2_PATH
__attribute__((target("avx2"))) static void nh_exp_many_avx2(double *x, int64_t n) {
    const __m256d low = _mm256_set1_pd(NH_EXP_LOW), high = _mm256_set1_pd(NH_EXP_HIGH);
    const __m256d inv_ln2 = _mm256_set1_pd(NH_EXP_INV_LN2);
    const __m256d ln2_hi = _mm256_set1_pd(NH_EXP_LN2_HI), ln2_lo = _mm256_set1_pd(NH_EXP_LN2_LO);
    const __m256d inf = _mm256_set1_pd(HUGE_VAL), zero = _mm256_setzero_pd();
    int64_t i = 0;
    for (; i + 4 <= n; i += 4) {
        __m256d xi = _mm256_loadu_pd(x + i);
        __m256d in = _mm256_min_pd(_mm256_max_pd(xi, low), high); /* NaN: low, then fixed */
        __m256d k = _mm256_round_pd(_mm256_mul_pd(in, inv_ln2),
                                    _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC);
        __m256d r = _mm256_sub_pd(_mm256_sub_pd(in, _mm256_mul_pd(k, ln2_hi)),
                                  _mm256_mul_pd(k, ln2_lo));
        __m256d p = _mm256_set1_pd(NH_EXP_COEFFICIENTS[NH_EXP_DEGREE]);
        for (int j = NH_EXP_DEGREE - 1; j >= 0; j--)
            p = _mm256_add_pd(_mm256_mul_pd(p, r), _mm256_set1_pd(NH_EXP_COEFFICIENTS[j]));
        __m256i e = _mm256_cvtepi32_epi64(_mm256_cvtpd_epi32(k)); /* k is a whole number */
        e = _mm256_slli_epi64(_mm256_add_epi64(e, _mm256_set1_epi64x(1023)), 52);
        __m256d y = _mm256_mul_pd(p, _mm256_castsi256_pd(e));
        y = _mm256_blendv_pd(y, zero, _mm256_cmp_pd(xi, low, _CMP_LT_OQ));
        y = _mm256_blendv_pd(y, inf, _mm256_cmp_pd(xi, high, _CMP_GT_OQ));
        y = _mm256_blendv_pd(y, xi, _mm256_cmp_pd(xi, xi, _CMP_UNORD_Q));
        _mm256_storeu_pd(x + i, y);
    }
    for (; i < n; i++) x[i] = nh_exp(x[i]);
}
#endif

static void nh_exp_many(double *x, int64_t n) {
#ifdef NH_HAVE_AVX2_PATH
    if (nh_use_avx2()) {
        nh_exp_many_avx2(x, n);
        return;
    }
#endif
    nh_exp_many_portable(x, n);
}

/* The currents of n samples of source s into out (n x s->n); updates the previous sample.
 * Compiled twice (AVX2 and portable): the same operations, vectorized or not. */
__attribute__((always_inline)) static inline void
nh_source_currents_body(const nh_hand *h, nh_source *s, int64_t n, const double *times,
                        const double *values, float *out) {
    const int32_t n_sa = s->n_sa, n_sa_ra = s->n_sa + s->n_ra, n_all = s->n;
    const int32_t n_thermo = n_all - n_sa_ra;
    const int32_t nch = s->n_channels, ra_lo = s->ra_lo, ra_hi = s->ra_hi;
    const int32_t *restrict col = s->column, *restrict pick = s->pick;
    const double *restrict pick_gain = s->pick_gain;
    const int32_t width = 3 * nch; /* of a sample's table */
    const double min_interval = s->min_interval, t_max = h->t_max, i_max = h->i_max;
    const double sigma2 = h->sigma2;
    /* the sample before the first: the source's previous one, or the first itself */
    const double *before = s->has_previous ? s->x_previous : values;
    double t_before = s->has_previous ? s->t_previous : times[0];
    /* NH_RATE_CHUNK samples at a time: first their rates and the thermoreceptors' tuning
     * (exp, vectorized over the chunk), then the currents */
    for (int64_t k0 = 0; k0 < n; k0 += NH_RATE_CHUNK) {
        const int64_t k1 = k0 + NH_RATE_CHUNK < n ? k0 + NH_RATE_CHUNK : n;
        if (s->n_ra) {
            for (int64_t k = k0; k < k1; k++) {
                const double *restrict x = values + k * nch;
                double *restrict rate = s->table + (k - k0) * width + nch;
                double dt = times[k] - t_before;
                if (!(dt != dt) && !(dt >= min_interval)) dt = min_interval; /* np.maximum */
                if (dt > 0) {
                    const double per_s = 1.0 / dt;
                    for (int32_t j = ra_lo; j < ra_hi; j++)
                        rate[j] = fabs(x[j] - before[j]) * per_s;
                } else {
                    for (int32_t j = ra_lo; j < ra_hi; j++) rate[j] = 0.0;
                }
                before = x;
                t_before = times[k];
            }
        }
        if (n_thermo) {
            double *restrict tuning = s->tuning;
            for (int64_t k = k0; k < k1; k++) {
                const double *restrict x = values + k * nch;
                for (int32_t m = 0; m < n_thermo; m++) {
                    const double q = t_max - x[col[n_sa_ra + m]];
                    tuning[(k - k0) * n_thermo + m] = (-0.5 * (q * q)) / sigma2;
                }
            }
            nh_exp_many(tuning, (k1 - k0) * n_thermo);
        }
        for (int64_t k = k0; k < k1; k++) {
            const double *restrict x = values + k * nch;
            const double *restrict tuning = s->tuning + (k - k0) * n_thermo;
            double *restrict table = s->table + (k - k0) * width;
            float *restrict row = out + k * n_all;
            if (n_sa)
                for (int32_t j = 0; j < nch; j++) table[j] = fabs(x[j]);
            for (int32_t m = 0; m < n_thermo; m++) {
                const double below = i_max * tuning[m];
                const int32_t j = col[n_sa_ra + m];
                table[2 * nch + j] = x[j] >= t_max ? i_max : below;
            }
            for (int32_t i = 0; i < n_all; i++) row[i] = (float)(pick_gain[i] * table[pick[i]]);
        }
    }
    if (s->n_ra && n > 0) {
        memcpy(s->x_previous, values + (n - 1) * nch, (size_t)nch * sizeof(double));
        s->t_previous = times[n - 1];
        s->has_previous = 1;
    }
}

static void nh_source_currents_portable(const nh_hand *h, nh_source *s, int64_t n,
                                        const double *times, const double *values, float *out) {
    nh_source_currents_body(h, s, n, times, values, out);
}

#ifdef NH_HAVE_AVX2_PATH
__attribute__((target("avx2"))) static void
nh_source_currents_avx2(const nh_hand *h, nh_source *s, int64_t n, const double *times,
                        const double *values, float *out) {
    nh_source_currents_body(h, s, n, times, values, out);
}
#endif

static void nh_source_currents(const nh_hand *h, nh_source *s, int64_t n, const double *times,
                               const double *values, float *out) {
#ifdef NH_HAVE_AVX2_PATH
    if (nh_use_avx2()) {
        nh_source_currents_avx2(h, s, n, times, values, out);
        return;
    }
#endif
    nh_source_currents_portable(h, s, n, times, values, out);
}

/* The currents of samples of a source without queueing them (the same function as push);
 * updates the source's previous sample. For tests against currents.py. */
void nh_hand_currents(nh_hand *h, int32_t source, int64_t n, const double *times,
                      const double *values, float *out) {
    nh_source_currents(h, &h->sources[source], n, times, values, out);
}

/* ---- the queue ----------------------------------------------------------------------- */

static int nh_reserve(nh_source *s, int64_t more) {
    if (s->q_len + more <= s->q_cap) return 0;
    int64_t cap = s->q_cap ? s->q_cap : 64;
    while (cap < s->q_len + more) cap *= 2;
    int64_t *step = realloc(s->q_step, (size_t)cap * sizeof(int64_t));
    if (!step) return -1;
    s->q_step = step;
    float *base = realloc(s->q_base, ((size_t)cap * (size_t)s->n + 2 * NH_PAD) * sizeof(float));
    if (!base) return -1;
    if (!s->q_base) memset(base, 0, NH_PAD * sizeof(float)); /* read, never used */
    s->q_base = base;
    s->q_current = base + NH_PAD;
    memset(s->q_current + cap * s->n, 0, NH_PAD * sizeof(float));
    s->q_cap = cap;
    return 0;
}

/* Stable sort of the queue by step (only when a push breaks the order: samples out of time
 * order, or late samples while later ones wait). Merge sort of indices, then a gather. */
static int nh_sort_queue(nh_source *s) {
    int64_t n = s->q_len;
    int64_t *idx = malloc((size_t)n * 2 * sizeof(int64_t));
    int64_t *step = malloc((size_t)n * sizeof(int64_t));
    float *cur = malloc((size_t)n * (size_t)(s->n ? s->n : 1) * sizeof(float));
    if (!idx || !step || !cur) {
        free(idx);
        free(step);
        free(cur);
        return -1;
    }
    int64_t *a = idx, *b = idx + n;
    for (int64_t i = 0; i < n; i++) a[i] = i;
    for (int64_t width = 1; width < n; width *= 2) {
        for (int64_t lo = 0; lo < n; lo += 2 * width) {
            int64_t mid = lo + width < n ? lo + width : n;
            int64_t hi = lo + 2 * width < n ? lo + 2 * width : n;
            int64_t i = lo, j = mid, k = lo;
            while (i < mid && j < hi) b[k++] = s->q_step[a[j]] < s->q_step[a[i]] ? a[j++] : a[i++];
            while (i < mid) b[k++] = a[i++];
            while (j < hi) b[k++] = a[j++];
        }
        int64_t *t = a;
        a = b;
        b = t;
    }
    for (int64_t i = 0; i < n; i++) {
        step[i] = s->q_step[a[i]];
        memcpy(cur + i * s->n, s->q_current + a[i] * s->n, (size_t)s->n * sizeof(float));
    }
    memcpy(s->q_step, step, (size_t)n * sizeof(int64_t));
    memcpy(s->q_current, cur, (size_t)n * (size_t)s->n * sizeof(float));
    free(idx);
    free(step);
    free(cur);
    return 0;
}

/* The steps of n samples (late ones set to current_step); returns the number of late ones.
 * numpy's astype(int64) on x86-64 gives INT64_MIN for NaN and out of range values: so here.
 * Compiled twice, for the vector instructions of AVX2 (rounding without a library call). */
__attribute__((always_inline)) static inline int64_t
nh_steps_body(const nh_hand *h, int64_t n, const double *restrict times, int64_t current_step,
              int64_t *restrict out) {
    const double t0 = h->t0, dt = h->dt;
    const int unit = dt == 1.0; /* dividing by 1 changes nothing: the slow part, left out */
    int64_t late = 0;
    for (int64_t k = 0; k < n; k++) {
        double ms = (times[k] - t0) * 1000.0;
        double x = ceil((unit ? ms : ms / dt) - 1e-9);
        int64_t step = x >= -9223372036854775808.0 && x < 9223372036854775808.0 ? (int64_t)x
                                                                                 : INT64_MIN;
        late += step < current_step;
        out[k] = step < current_step ? current_step : step;
    }
    return late;
}

static int64_t nh_steps_portable(const nh_hand *h, int64_t n, const double *times,
                                 int64_t current_step, int64_t *out) {
    return nh_steps_body(h, n, times, current_step, out);
}

#ifdef NH_HAVE_AVX2_PATH
__attribute__((target("avx2"))) static int64_t
nh_steps_avx2(const nh_hand *h, int64_t n, const double *times, int64_t current_step,
              int64_t *out) {
    return nh_steps_body(h, n, times, current_step, out);
}
#endif

/* Keep n samples of a source for the next run: times (n,), values (n x n_channels),
 * row-major float64 (copied). current_step: the encoder's next step. Returns the number of
 * late samples, -1 when out of memory (nothing kept). */
int64_t nh_hand_push(nh_hand *h, int32_t source, int64_t n, const double *times,
                     const double *values, int64_t current_step) {
    nh_source *s = &h->sources[source];
    if (n <= 0) return 0;
    if (s->r_len + n > s->r_cap) {
        int64_t cap = s->r_cap ? s->r_cap : 512;
        while (cap < s->r_len + n) cap *= 2;
        size_t ch = (size_t)(s->n_channels ? s->n_channels : 1);
        int64_t *step = realloc(s->r_step, (size_t)cap * sizeof(int64_t));
        if (!step) return -1;
        s->r_step = step;
        double *time = realloc(s->r_time, (size_t)cap * sizeof(double));
        if (!time) return -1;
        s->r_time = time;
        double *value = realloc(s->r_value, (size_t)cap * ch * sizeof(double));
        if (!value) return -1;
        s->r_value = value;
        s->r_cap = cap;
    }
    int64_t late;
#ifdef NH_HAVE_AVX2_PATH
    if (nh_use_avx2()) late = nh_steps_avx2(h, n, times, current_step, s->r_step + s->r_len);
    else
#endif
        late = nh_steps_portable(h, n, times, current_step, s->r_step + s->r_len);
    memcpy(s->r_time + s->r_len, times, (size_t)n * sizeof(double));
    memcpy(s->r_value + s->r_len * s->n_channels, values,
           (size_t)n * (size_t)s->n_channels * sizeof(double));
    s->r_len += n;
    return late;
}

/* The samples pushed since the last run -> their currents, queued (in push order, then the
 * queue stably sorted by step if they broke its order); and how many are due by `end`. */
static int nh_source_prepare(const nh_hand *h, nh_source *s, int64_t end, int64_t n_steps) {
    int64_t n = s->r_len;
    if (n) {
        if (nh_reserve(s, n)) return -1;
        int64_t at = s->q_len;
        int sorted = 1;
        for (int64_t k = 0; k < n; k++) {
            if (at + k > 0 && s->r_step[k] < (k ? s->r_step[k - 1] : s->q_step[at - 1]))
                sorted = 0;
            s->q_step[at + k] = s->r_step[k];
        }
        nh_source_currents(h, s, n, s->r_time, s->r_value, s->q_current + at * s->n);
        s->q_len += n;
        s->r_len = 0;
        if (!sorted && nh_sort_queue(s)) return -1;
    }
    int64_t lo = 0, hi = s->q_len; /* the samples due: step < end */
    while (lo < hi) {
        int64_t mid = lo + (hi - lo) / 2;
        if (s->q_step[mid] < end) lo = mid + 1;
        else hi = mid;
    }
    s->due = n_steps ? lo : 0;
    return 0;
}

/* ---- the neurons --------------------------------------------------------------------- */

static int nh_grow_spikes(nh_block *b) {
    int64_t cap = b->cap ? 2 * b->cap : 4096;
    int64_t *step = realloc(b->spike_step, (size_t)cap * sizeof(int64_t));
    if (!step) return -1;
    b->spike_step = step;
    int32_t *neuron = realloc(b->spike_neuron, (size_t)cap * sizeof(int32_t));
    if (!neuron) return -1;
    b->spike_neuron = neuron;
    b->cap = cap;
    return 0;
}

/* A block's view of the queues: for each overlapping source, the next sample to take effect
 * and the overlap of its neurons with the block. */
typedef struct {
    int32_t n;
    nh_source *src[NH_BLOCK_NEURONS];
    int64_t next[NH_BLOCK_NEURONS];
    int32_t lo[NH_BLOCK_NEURONS], hi[NH_BLOCK_NEURONS]; /* overlap, layout neuron ids */
} nh_cursor;

static int64_t nh_cursor_init(const nh_hand *h, const nh_block *b, nh_cursor *cur) {
    int64_t first = NH_NO_STEP;
    cur->n = b->n_sources;
    for (int32_t k = 0; k < b->n_sources; k++) {
        nh_source *s = &h->sources[b->sources[k]];
        cur->src[k] = s;
        cur->next[k] = 0;
        cur->lo[k] = s->first > b->lo ? s->first : b->lo;
        cur->hi[k] = s->first + s->n < b->hi ? s->first + s->n : b->hi;
        if (s->due && s->q_step[0] < first) first = s->q_step[0];
    }
    return first;
}

/* The samples due by `step` take effect: the last of each source sets the block's drive
 * (current + 140, float32). Returns the step of the next sample due in this run. */
static int64_t nh_cursor_apply(nh_cursor *cur, int64_t step, int32_t block_lo, float *drive) {
    int64_t next = NH_NO_STEP;
    for (int32_t k = 0; k < cur->n; k++) {
        nh_source *s = cur->src[k];
        int64_t j = cur->next[k];
        while (j < s->due && s->q_step[j] <= step) j++;
        if (j != cur->next[k]) {
            const float *row = s->q_current + (j - 1) * s->n;
            for (int32_t i = cur->lo[k]; i < cur->hi[k]; i++)
                drive[i - block_lo] = row[i - s->first] + 140.0f;
            cur->next[k] = j;
        }
        if (j < s->due && s->q_step[j] < next) next = s->q_step[j];
    }
    return next;
}

/* After the run: the held currents of the block are those of the last samples applied. */
static void nh_cursor_finish(const nh_cursor *cur, float *current) {
    for (int32_t k = 0; k < cur->n; k++) {
        const nh_source *s = cur->src[k];
        if (!s->due) continue;
        const float *row = s->q_current + (s->due - 1) * s->n;
        for (int32_t i = cur->lo[k]; i < cur->hi[k]; i++) current[i] = row[i - s->first];
    }
}

/* One block over the steps [start, end), portable: the statement of the operations, lane by
 * lane (the order of izh_step above). */
static void nh_block_run_portable(nh_hand *h, nh_block *b, int64_t start, int64_t end) {
    const int32_t lo = b->lo, width = b->hi - b->lo;
    float v[NH_BLOCK_NEURONS], u[NH_BLOCK_NEURONS], drive[NH_BLOCK_NEURONS];
    const float *decay = h->decay + lo, *gain = h->gain + lo, *c = h->c + lo, *d = h->d + lo;
    const float *v_peak = h->v_peak + lo;
    const float hh = h->h, hk004 = h->hk004, k1 = h->k1;
    nh_cursor cur;
    int64_t next = nh_cursor_init(h, b, &cur);
    for (int32_t i = 0; i < width; i++) {
        v[i] = h->v[lo + i];
        u[i] = h->u[lo + i];
        drive[i] = h->current[lo + i] + 140.0f;
    }
    int64_t count = 0, limit = -1, *spike_step = NULL; /* grow when count > limit */
    int32_t *spike_neuron = NULL;
    for (int64_t step = start; step < end; step++) {
        if (step >= next) next = nh_cursor_apply(&cur, step, lo, drive);
        if (count > limit) {
            b->n_spikes = count;
            if (b->cap - count < width && nh_grow_spikes(b)) {
                b->failed = 1;
                break;
            }
            spike_step = b->spike_step;
            spike_neuron = b->spike_neuron;
            limit = b->cap - width;
        }
        for (int32_t i = 0; i < width; i++) {
            if (izh_neuron(v + i, u + i, drive[i], c[i], d[i], v_peak[i], decay[i], gain[i], hh,
                           hk004, k1)) {
                spike_step[count] = step;
                spike_neuron[count] = lo + i;
                count++;
            }
        }
    }
    if (!b->failed) b->n_spikes = count;
    for (int32_t i = 0; i < width; i++) {
        h->v[lo + i] = v[i];
        h->u[lo + i] = u[i];
    }
    nh_cursor_finish(&cur, h->current);
}

#ifdef NH_HAVE_AVX2_PATH
/* The same with B vectors of 8 neurons in AVX2 registers (no fused multiply-add: the same
 * bits). B is a constant in each instance below; the loops over the vectors are unrolled
 * explicitly, without which GCC keeps v and u in memory, not registers.
 *
 * S (scaled), where h is a power of two (dt = 1 ms: h = 0.5): the kernel keeps U = h u and
 * the drive as h (I + 140), with d and the u gain scaled by h, and steps
 *     U <- U + (h d if fired);  hw = h (I + 140) - U;  ...;  U <- (1 - dt a) U + (h dt a b) v
 * which saves the multiply of hw. Scaling by a power of two is exact, and these values are
 * never subnormal (u is a sum of products far from 1e-38, or 0), so every U is exactly h u
 * and the spikes are those of the unscaled operations, bit for bit. */
__attribute__((target("avx2"), always_inline)) static inline void
nh_block_run_avx2_b(nh_hand *h, nh_block *b, int64_t start, int64_t end, const int B,
                    const int S) {
    const int32_t lo = b->lo;
    /* v and u in registers; the drive and the constants are read from memory (the loads
     * are off the critical path, and 16 registers do not hold them all for B = 4), from
     * copies on the stack, which the stack pointer addresses: no register holds a pointer
     * to them, which leaves enough for v and u not to spill */
    __m256 v[NH_BLOCK_VECTORS], u[NH_BLOCK_VECTORS];
#define NH_LANES(name) float name[NH_BLOCK_NEURONS] __attribute__((aligned(32)))
    NH_LANES(drive);
    NH_LANES(vp);
    NH_LANES(c);
    NH_LANES(d);
    NH_LANES(decay);
    NH_LANES(gain);
#undef NH_LANES
    const float scale = S ? h->h : 1.0f; /* of u, d, the u gain and the drive */
    for (int i = 0; i < 8 * B; i++) {
        vp[i] = h->v_peak[lo + i];
        c[i] = h->c[lo + i];
        d[i] = scale * h->d[lo + i];
        decay[i] = h->decay[lo + i];
        gain[i] = scale * h->gain[lo + i];
    }
    const __m256 vh = _mm256_set1_ps(h->h), k4 = _mm256_set1_ps(h->hk004);
    const __m256 k1 = _mm256_set1_ps(h->k1), vscale = _mm256_set1_ps(scale);
    nh_cursor cur;
    int64_t next = nh_cursor_init(h, b, &cur);
    int64_t count = 0, limit = -1, *spike_step = NULL; /* grow when count > limit */
    int32_t *spike_neuron = NULL;
    _Pragma("GCC unroll 4") for (int j = 0; j < B; j++) {
        const int32_t i = lo + 8 * j;
        v[j] = _mm256_loadu_ps(h->v + i);
        u[j] = _mm256_mul_ps(vscale, _mm256_loadu_ps(h->u + i));
        _mm256_store_ps(drive + 8 * j, _mm256_mul_ps(vscale, _mm256_add_ps(
            _mm256_loadu_ps(h->current + i), _mm256_set1_ps(140.0f))));
    }
    const __m256 k140 = _mm256_set1_ps(140.0f);
    for (int64_t step = start; step < end; step++) {
        if (step >= next) {
            /* as nh_cursor_apply, in registers: the source's row, read at the block's
             * lanes (the queue's padding covers what lies outside the row), replaces the
             * drive where the source's lanes are */
            next = NH_NO_STEP;
            for (int32_t k = 0; k < cur.n; k++) {
                const nh_source *s = cur.src[k];
                int64_t j = cur.next[k];
                if (j < s->due && s->q_step[j] <= step) {
                    do j++;
                    while (j < s->due && s->q_step[j] <= step);
                    const float *row = s->q_current + (j - 1) * s->n + (lo - s->first);
                    const float *lane = (const float *)(b->lanes + k * NH_BLOCK_NEURONS);
                    _Pragma("GCC unroll 4") for (int jv = 0; jv < B; jv++) {
                        __m256 now = _mm256_add_ps(_mm256_loadu_ps(row + 8 * jv), k140);
                        _mm256_store_ps(drive + 8 * jv, _mm256_blendv_ps(
                            _mm256_load_ps(drive + 8 * jv), _mm256_mul_ps(vscale, now),
                            _mm256_loadu_ps(lane + 8 * jv)));
                    }
                    cur.next[k] = j;
                }
                if (j < s->due && s->q_step[j] < next) next = s->q_step[j];
            }
        }
        if (count > limit) { /* local copies: no other thread writes near them */
            b->n_spikes = count;
            if (b->cap - count < 8 * B && nh_grow_spikes(b)) {
                b->failed = 1;
                break;
            }
            spike_step = b->spike_step;
            spike_neuron = b->spike_neuron;
            limit = b->cap - 8 * B;
        }
        uint32_t bits = 0;
        _Pragma("GCC unroll 4") for (int j = 0; j < B; j++) {
            __m256 vi = v[j], ui = u[j];
            __m256 fire = _mm256_cmp_ps(vi, _mm256_loadu_ps(vp + 8 * j), _CMP_GE_OQ);
            vi = _mm256_blendv_ps(vi, _mm256_loadu_ps(c + 8 * j), fire);
            ui = _mm256_add_ps(ui, _mm256_and_ps(fire, _mm256_loadu_ps(d + 8 * j)));
            __m256 hw = _mm256_sub_ps(_mm256_load_ps(drive + 8 * j), ui);
            if (!S) hw = _mm256_mul_ps(vh, hw);
            vi = _mm256_add_ps(_mm256_mul_ps(_mm256_add_ps(_mm256_mul_ps(k4, vi), k1), vi), hw);
            vi = _mm256_add_ps(_mm256_mul_ps(_mm256_add_ps(_mm256_mul_ps(k4, vi), k1), vi), hw);
            u[j] = _mm256_add_ps(_mm256_mul_ps(_mm256_loadu_ps(decay + 8 * j), ui),
                                 _mm256_mul_ps(_mm256_loadu_ps(gain + 8 * j), vi));
            v[j] = vi;
            bits |= (uint32_t)_mm256_movemask_ps(fire) << (8 * j);
        }
        /* the first two spikes without a branch (stores past the count are overwritten
         * later; the room check leaves space for them), the rare others in a loop */
        for (int k = 0; k < 2; k++) {
            spike_step[count] = step;
            spike_neuron[count] = lo + __builtin_ctz(bits | 0x80000000u);
            count += bits != 0;
            bits &= bits - 1;
        }
        while (bits) {
            spike_step[count] = step;
            spike_neuron[count] = lo + __builtin_ctz(bits);
            count++;
            bits &= bits - 1;
        }
    }
    if (!b->failed) b->n_spikes = count;
    _Pragma("GCC unroll 4") for (int j = 0; j < B; j++) {
        _mm256_storeu_ps(h->v + lo + 8 * j, v[j]);
        _mm256_storeu_ps(h->u + lo + 8 * j, _mm256_mul_ps(_mm256_set1_ps(1.0f / scale), u[j]));
    }
    nh_cursor_finish(&cur, h->current);
}

__attribute__((target("avx2"))) static void nh_block_run_avx2(nh_hand *h, nh_block *b,
                                                              int64_t start, int64_t end) {
    int e;
    const int scaled = frexpf(h->h, &e) == 0.5f && e > -60; /* a power of two, 1 / h exact */
    switch ((b->hi - b->lo) / 8 + 4 * scaled) {
    case 1: nh_block_run_avx2_b(h, b, start, end, 1, 0); break;
    case 2: nh_block_run_avx2_b(h, b, start, end, 2, 0); break;
    case 3: nh_block_run_avx2_b(h, b, start, end, 3, 0); break;
    case 4: nh_block_run_avx2_b(h, b, start, end, 4, 0); break;
    case 5: nh_block_run_avx2_b(h, b, start, end, 1, 1); break;
    case 6: nh_block_run_avx2_b(h, b, start, end, 2, 1); break;
    case 7: nh_block_run_avx2_b(h, b, start, end, 3, 1); break;
    default: nh_block_run_avx2_b(h, b, start, end, 4, 1); break;
    }
}
#endif

static void nh_run_block(nh_hand *h, nh_block *b) {
#ifdef NH_HAVE_AVX2_PATH
    if (nh_use_avx2()) {
        nh_block_run_avx2(h, b, h->run_start, h->run_end);
        return;
    }
#endif
    nh_block_run_portable(h, b, h->run_start, h->run_end);
}

/* The sources of one thread (owner), those the other thread also needs first. Sets each
 * source's `ready` to job once its currents are queued. Returns -1 when out of memory. */
static int nh_prepare_owned(nh_hand *h, int32_t owner, int64_t job) {
    int failed = 0;
    for (int32_t pass = 0; pass < 2; pass++) {
        for (int32_t k = 0; k < h->n_sources; k++) {
            nh_source *s = &h->sources[k];
            int shared = s->owner == 0 && h->split < h->n_blocks &&
                         s->first + s->n > h->blocks[h->split].lo;
            if (s->owner != owner || shared != (pass == 0)) continue;
            failed |= nh_source_prepare(h, s, h->run_end, h->run_end - h->run_start) != 0;
            __atomic_store_n(&s->ready, job, __ATOMIC_RELEASE);
        }
    }
    return failed ? -1 : 0;
}

/* ---- the second thread --------------------------------------------------------------- */

#ifdef NH_HAVE_THREADS
#define NH_WORKER_SPIN_NS 300000 /* a worker waits this long for the next run before it sleeps */

static int64_t nh_now_ns(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (int64_t)t.tv_sec * 1000000000 + t.tv_nsec;
}

static inline void nh_relax(void) {
#if defined(__x86_64__) || defined(__i386__)
    __builtin_ia32_pause();
#endif
}

/* Spin while *at == seen (and *quit, if given, is 0), at most spin_ns; returns the value
 * last read. */
static int64_t nh_spin_while(const int64_t *at, int64_t seen, const int32_t *quit,
                             int64_t spin_ns) {
    int64_t deadline = nh_now_ns() + spin_ns, value;
    for (int32_t k = 1;; k++) {
        value = __atomic_load_n(at, __ATOMIC_ACQUIRE);
        if (value != seen || (quit && __atomic_load_n(quit, __ATOMIC_ACQUIRE))) return value;
        nh_relax();
        if (!(k & 255) && nh_now_ns() > deadline) return value;
    }
}

/* The worker's part of a run: the currents of its sources, then the second half's blocks,
 * each once the sources it shares with the first half are ready (the first thread
 * prepares those before anything else). */
static void nh_worker_job(nh_hand *h, int64_t job) {
    if (nh_prepare_owned(h, 1, job)) h->worker.failed = 1;
    for (int32_t k = h->split; k < h->n_blocks; k++) {
        nh_block *b = &h->blocks[k];
        for (int32_t j = 0; j < b->n_sources; j++) {
            const nh_source *s = &h->sources[b->sources[j]];
            while (s->owner != 1 && __atomic_load_n(&s->ready, __ATOMIC_ACQUIRE) != job)
                nh_relax();
        }
        nh_run_block(h, b);
    }
}

static void *nh_worker_main(void *arg) {
    nh_hand *h = arg;
    nh_worker *w = &h->worker;
    int64_t seen = 0;
    for (;;) {
        int64_t job = nh_spin_while(&w->posted, seen, &w->quit, NH_WORKER_SPIN_NS);
        if (job == seen) {
            pthread_mutex_lock(&w->mu);
            while ((job = __atomic_load_n(&w->posted, __ATOMIC_ACQUIRE)) == seen && !w->quit)
                pthread_cond_wait(&w->wake, &w->mu);
            int32_t quit = w->quit;
            pthread_mutex_unlock(&w->mu);
            if (quit) return NULL;
        }
        seen = job;
        nh_worker_job(h, job);
        pthread_mutex_lock(&w->mu);
        __atomic_store_n(&w->completed, seen, __ATOMIC_RELEASE);
        pthread_cond_signal(&w->finished);
        pthread_mutex_unlock(&w->mu);
    }
}

static int nh_worker_start(nh_hand *h) {
    nh_worker *w = &h->worker;
    if (w->started && w->pid == getpid()) return 0;
    /* first use, or a forked child, where the worker does not exist: start one */
    pthread_mutex_init(&w->mu, NULL);
    pthread_cond_init(&w->wake, NULL);
    pthread_cond_init(&w->finished, NULL);
    w->posted = w->completed = 0;
    for (int32_t k = 0; k < h->n_sources; k++) h->sources[k].ready = 0;
    w->quit = 0;
    w->started = 0;
    if (pthread_create(&w->thread, NULL, nh_worker_main, h)) return -1;
    w->started = 1;
    w->pid = getpid();
    return 0;
}

static void nh_worker_stop(nh_hand *h) {
    nh_worker *w = &h->worker;
    if (!w->started || w->pid != getpid()) return;
    pthread_mutex_lock(&w->mu);
    __atomic_store_n(&w->quit, 1, __ATOMIC_RELEASE);
    pthread_cond_signal(&w->wake);
    pthread_mutex_unlock(&w->mu);
    pthread_join(w->thread, NULL);
    w->started = 0;
}

/* Start the second thread now rather than at the first run that uses it. Returns -1 when it
 * cannot be started (runs then use one thread). */
int32_t nh_hand_start_worker(nh_hand *h) { return nh_worker_start(h) ? -1 : 0; }

/* A run on two threads: the worker's sources and the second half's blocks there, the rest
 * here. Returns 1 when the worker cannot be started (nothing done), -1 when out of memory. */
static int nh_run_two(nh_hand *h) {
    nh_worker *w = &h->worker;
    if (nh_worker_start(h)) return 1;
    w->failed = 0;
    pthread_mutex_lock(&w->mu);
    int64_t job = w->posted + 1;
    __atomic_store_n(&w->posted, job, __ATOMIC_RELEASE);
    pthread_cond_signal(&w->wake);
    pthread_mutex_unlock(&w->mu);
    int failed = nh_prepare_owned(h, 0, job);
    for (int32_t k = 0; k < h->split; k++) nh_run_block(h, &h->blocks[k]);
    if (nh_spin_while(&w->completed, job - 1, NULL, 20000000) != job) {
        pthread_mutex_lock(&w->mu);
        while (__atomic_load_n(&w->completed, __ATOMIC_ACQUIRE) != job)
            pthread_cond_wait(&w->finished, &w->mu);
        pthread_mutex_unlock(&w->mu);
    }
    return failed || w->failed ? -1 : 0;
}
#else
int32_t nh_hand_start_worker(nh_hand *h) {
    (void)h;
    return -1;
}
#endif

/* Run the steps [start, start + n_steps) (start: the encoder's next step): the samples
 * pushed since the last run become currents, those due take effect, the neurons step.
 * threads: 1 or 2; two only where the run is long enough to gain from them (steps x vectors
 * of 8 neurons of at least two_threads_min). Returns the number of spikes (for
 * nh_hand_take), -1 when out of memory (the encoder is then unusable). *threads_used gets 1
 * or 2. */
int64_t nh_hand_run(nh_hand *h, int64_t start, int64_t n_steps, int32_t threads,
                    int32_t *threads_used) {
    if (n_steps < 0) n_steps = 0;
    h->run_start = start;
    h->run_end = start + n_steps;
    for (int32_t k = 0; k < h->n_blocks; k++) {
        h->blocks[k].n_spikes = 0;
        h->blocks[k].failed = 0;
    }
    *threads_used = 1;
    int ran = 0, failed = 0;
#ifdef NH_HAVE_THREADS
    if (threads >= 2 && h->split > 0 && h->split < h->n_blocks &&
        n_steps * (h->n / 8) >= h->two_threads_min) {
        int r = nh_run_two(h);
        if (r <= 0) {
            *threads_used = 2;
            ran = 1;
            failed = r < 0;
        }
    }
#else
    (void)threads;
#endif
    if (!ran) {
        for (int32_t k = 0; k < h->n_sources; k++)
            failed |= nh_source_prepare(h, &h->sources[k], h->run_end, n_steps) != 0;
        for (int32_t k = 0; k < h->n_blocks; k++) nh_run_block(h, &h->blocks[k]);
    }
    int64_t count = 0;
    for (int32_t k = 0; k < h->n_blocks; k++) {
        count += h->blocks[k].n_spikes;
        failed |= h->blocks[k].failed;
    }
    for (int32_t k = 0; k < h->n_sources; k++) { /* drop what took effect */
        nh_source *s = &h->sources[k];
        if (!s->due) continue;
        s->q_len -= s->due;
        memmove(s->q_step, s->q_step + s->due, (size_t)s->q_len * sizeof(int64_t));
        memmove(s->q_current, s->q_current + s->due * s->n,
                (size_t)s->q_len * (size_t)s->n * sizeof(float));
        s->due = 0;
    }
    return failed ? -1 : count;
}

/* The spikes of the last run in (step, neuron) order: the blocks are in neuron order and
 * each in step order, so within a step they are taken block after block (a counting sort
 * by step, or a merge where the run is long and has few spikes). time_s = t0 + (step x
 * dt) x 1e-3, as numpy computes it from the steps. */
void nh_hand_take(nh_hand *h, int32_t *neuron, int64_t *step, double *time_s) {
    int64_t n_steps = h->run_end - h->run_start, total = 0;
    for (int32_t k = 0; k < h->n_blocks; k++) total += h->blocks[k].n_spikes;
    if (!total) return;
    int64_t *at = NULL;
    if (n_steps <= 65536 || n_steps <= 4 * total) { /* a counting sort by step */
        if (h->take_cap < n_steps + 1) {
            free(h->take_at);
            h->take_at = malloc((size_t)(n_steps + 1) * sizeof(int64_t));
            h->take_cap = h->take_at ? n_steps + 1 : 0;
        }
        at = h->take_at;
    }
    if (at) { /* locals and restrict: else the stores to the output reload every field */
        const int64_t run_start = h->run_start;
        const double t0 = h->t0, dt = h->dt;
        int64_t *restrict count = at;
        memset(count, 0, (size_t)(n_steps + 1) * sizeof(int64_t));
        for (int32_t k = 0; k < h->n_blocks; k++) {
            const int64_t *restrict st = h->blocks[k].spike_step;
            const int64_t m = h->blocks[k].n_spikes;
            for (int64_t j = 0; j < m; j++) count[st[j] - run_start + 1]++;
        }
        for (int64_t i = 1; i <= n_steps; i++) count[i] += count[i - 1];
        int32_t *restrict out_neuron = neuron;
        int64_t *restrict out_step = step;
        double *restrict out_time = time_s;
        for (int32_t k = 0; k < h->n_blocks; k++) {
            const int64_t *restrict st = h->blocks[k].spike_step;
            const int32_t *restrict id = h->blocks[k].spike_neuron;
            const int64_t m = h->blocks[k].n_spikes;
            for (int64_t j = 0; j < m; j++) {
                const int64_t s_j = st[j], o = count[s_j - run_start]++;
                out_neuron[o] = id[j];
                out_step[o] = s_j;
                out_time[o] = t0 + ((double)s_j * dt) * 1e-3;
            }
        }
        return;
    }
    int64_t head[256], *heads = head; /* the merge: little memory */
    if (h->n_blocks > 256) heads = calloc((size_t)h->n_blocks, sizeof(int64_t));
    if (!heads) return;
    for (int32_t k = 0; k < h->n_blocks; k++) heads[k] = 0;
    int64_t out = 0;
    for (;;) {
        int64_t st = NH_NO_STEP;
        for (int32_t k = 0; k < h->n_blocks; k++) {
            const nh_block *b = &h->blocks[k];
            if (heads[k] < b->n_spikes && b->spike_step[heads[k]] < st) st = b->spike_step[heads[k]];
        }
        if (st == NH_NO_STEP) break;
        double t = h->t0 + ((double)st * h->dt) * 1e-3;
        for (int32_t k = 0; k < h->n_blocks; k++) {
            const nh_block *b = &h->blocks[k];
            int64_t j = heads[k];
            while (j < b->n_spikes && b->spike_step[j] == st) {
                neuron[out] = b->spike_neuron[j++];
                step[out] = st;
                time_s[out] = t;
                out++;
            }
            heads[k] = j;
        }
    }
    if (heads != head) free(heads);
}

/* ---- set-up -------------------------------------------------------------------------- */

void nh_hand_free(nh_hand *h) {
    if (!h) return;
#ifdef NH_HAVE_THREADS
    nh_worker_stop(h);
#endif
    for (int32_t k = 0; k < h->n_sources; k++) {
        nh_source *s = &h->sources[k];
        free(s->column);
        free(s->x_previous);
        free(s->pick);
        free(s->pick_gain);
        free(s->table);
        free(s->tuning);
        free(s->q_step);
        free(s->q_base);
        free(s->r_step);
        free(s->r_time);
        free(s->r_value);
    }
    for (int32_t k = 0; k < h->n_blocks; k++) {
        free(h->blocks[k].sources);
        free(h->blocks[k].lanes);
        free(h->blocks[k].spike_step);
        free(h->blocks[k].spike_neuron);
    }
    free(h->take_at);
    free(h->sources);
    free(h->blocks);
    free(h);
}

static nh_block *nh_alloc_blocks(int32_t n) {
    size_t size = (size_t)n * sizeof(nh_block);
    void *p = NULL;
#ifdef NH_HAVE_THREADS
    if (posix_memalign(&p, 64, size)) return NULL;
#else
    p = malloc(size);
    if (!p) return NULL;
#endif
    memset(p, 0, size);
    return p;
}

/* Split vectors [v0, v1) into blocks of at most NH_BLOCK_VECTORS, as even as possible. */
static int32_t nh_plan(nh_block *out, int32_t v0, int32_t v1) {
    int32_t n = v1 - v0, count = (n + NH_BLOCK_VECTORS - 1) / NH_BLOCK_VECTORS, at = v0;
    for (int32_t k = 0; k < count; k++) {
        int32_t size = n / count + (k < n % count);
        out[k].lo = 8 * at;
        out[k].hi = 8 * (at + size);
        at += size;
    }
    return count;
}

/* An encoder of n neurons (a multiple of 8) and n_sources sources: source k has neurons
 * [first[k], first[k] + count[k]) and channels[k] values a sample, sample period
 * min_interval[k]; kind, column and gain list the sources' neurons one after the other.
 * State and constants: the padded arrays of izhikevich.Population and step_constants, which
 * the caller keeps alive. Thermoreceptor tuning: t_max, sigma2 = sigma^2, i_max. Returns
 * NULL when out of memory or when a source's neurons are out of range. */
nh_hand *nh_hand_new(int32_t n, int32_t n_sources, const int32_t *first, const int32_t *count,
                     const int32_t *channels, const double *min_interval, const int32_t *kind,
                     const int32_t *column, const double *gain, float *v, float *u,
                     float *current, const float *decay, const float *gain_u, const float *c,
                     const float *d, const float *v_peak, float h_, float hk004, float k1,
                     double t0, double dt, double t_max, double sigma2, double i_max,
                     int32_t two_threads_min) {
    if (n % 8 || n < 0) return NULL;
    nh_hand *h = calloc(1, sizeof(nh_hand));
    if (!h) return NULL;
    h->n = n;
    h->v = v;
    h->u = u;
    h->current = current;
    h->decay = decay;
    h->gain = gain_u;
    h->c = c;
    h->d = d;
    h->v_peak = v_peak;
    h->h = h_;
    h->hk004 = hk004;
    h->k1 = k1;
    h->t0 = t0;
    h->dt = dt;
    h->t_max = t_max;
    h->sigma2 = sigma2;
    h->i_max = i_max;
    h->two_threads_min = two_threads_min;
    h->n_sources = n_sources;
    h->sources = calloc((size_t)(n_sources ? n_sources : 1), sizeof(nh_source));
    int32_t vectors = n / 8, half = NH_HALF(vectors);
    h->blocks = nh_alloc_blocks(vectors ? vectors : 1);
    if (!h->sources || !h->blocks) goto fail;
    int64_t at = 0;
    for (int32_t k = 0; k < n_sources; k++) {
        nh_source *s = &h->sources[k];
        s->first = first[k];
        s->n = count[k];
        s->n_channels = channels[k];
        s->min_interval = min_interval[k];
        if (s->first < 0 || s->n < 0 || s->first + s->n > n || s->n_channels < 0) goto fail;
        size_t m = (size_t)(s->n ? s->n : 1), ch = (size_t)(s->n_channels ? s->n_channels : 1);
        s->column = malloc(m * sizeof(int32_t));
        s->x_previous = calloc(ch, sizeof(double));
        s->pick = malloc(m * sizeof(int32_t));
        s->pick_gain = malloc(m * sizeof(double));
        s->table = calloc(3 * ch * NH_RATE_CHUNK, sizeof(double));
        s->tuning = calloc(m * NH_RATE_CHUNK, sizeof(double));
        if (!s->column || !s->x_previous || !s->pick || !s->pick_gain || !s->table ||
            !s->tuning)
            goto fail;
        s->ra_lo = s->n_channels;
        s->ra_hi = 0;
        int32_t m_at = 0;
        for (int32_t want = NH_SA; want <= NH_THERMO; want++) {
            for (int32_t i = 0; i < s->n; i++) {
                int32_t kd = kind[at + i], cl = column[at + i];
                if (cl < 0 || cl >= s->n_channels || kd < NH_SA || kd > NH_THERMO) goto fail;
                if (kd != want) continue;
                s->column[m_at] = cl;
                s->pick[i] = kd * s->n_channels + cl; /* NH_SA 0, NH_RA 1, NH_THERMO 2 */
                s->pick_gain[i] = kd == NH_THERMO ? 1.0 : gain[at + i];
                m_at++;
                s->n_sa += kd == NH_SA;
                s->n_ra += kd == NH_RA;
                if (kd == NH_RA && cl < s->ra_lo) s->ra_lo = cl;
                if (kd == NH_RA && cl >= s->ra_hi) s->ra_hi = cl + 1;
            }
        }
        at += s->n;
    }
    h->split = nh_plan(h->blocks, 0, half);
    h->n_blocks = h->split + nh_plan(h->blocks + h->split, half, vectors);
    for (int32_t k = 0; k < n_sources; k++) /* the thread of its first neuron's half */
        h->sources[k].owner = h->split < h->n_blocks && h->sources[k].first >= 8 * half;
    for (int32_t k = 0; k < h->n_blocks; k++) {
        nh_block *b = &h->blocks[k];
        b->sources = malloc((size_t)(n_sources ? n_sources : 1) * sizeof(int32_t));
        b->lanes = calloc((size_t)(n_sources ? n_sources : 1) * NH_BLOCK_NEURONS, sizeof(int32_t));
        if (!b->sources || !b->lanes) goto fail;
        for (int32_t j = 0; j < n_sources; j++) {
            const nh_source *s = &h->sources[j];
            if (!(s->n && s->first < b->hi && s->first + s->n > b->lo)) continue;
            int32_t *lanes = b->lanes + b->n_sources * NH_BLOCK_NEURONS;
            for (int32_t i = b->lo; i < b->hi; i++)
                lanes[i - b->lo] = i >= s->first && i < s->first + s->n ? -1 : 0;
            b->sources[b->n_sources++] = j;
        }
    }
    return h;
fail:
    nh_hand_free(h);
    return NULL;
}
