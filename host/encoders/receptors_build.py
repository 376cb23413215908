"""cffi build script of neurohand._receptors, the receptor neurons (csrc/receptors.c) and the
streaming core of the hand encoder (csrc/hand.c, which uses receptors.c's definitions).

Run by setuptools (cffi_modules in setup.py) during `pip install`. -ffp-contract=off keeps
every multiply and add separate, as numpy computes them, so C and the numpy reference give
the same spikes bit for bit.
"""

import runpy
from pathlib import Path

from cffi import FFI

_HERE = Path(__file__).resolve().parent

CDEF = """
int64_t nh_izh_run(int32_t n, float *v, float *u, float *current,
                   const float *decay, const float *gain, const float *c, const float *d,
                   const float *v_peak, float h, float hk004, float k1, int64_t n_steps,
                   const int64_t *ev_step, const int32_t *ev_first, const int32_t *ev_count,
                   const float *ev_values, int64_t n_events,
                   int64_t *spike_step, int32_t *spike_neuron, int64_t capacity,
                   int64_t *steps_done, int64_t *events_done, uint8_t *masks,
                   float *drive);
int64_t nh_differentiator(const double *times, int64_t n_in, double w_fast, double w_slow,
                          double tau_fast, double tau_slow, double threshold, double *state,
                          double *out_times);

typedef struct nh_hand nh_hand;
nh_hand *nh_hand_new(int32_t n, int32_t n_sources, const int32_t *first, const int32_t *count,
                     const int32_t *channels, const double *min_interval, const int32_t *kind,
                     const int32_t *column, const double *gain, float *v, float *u,
                     float *current, const float *decay, const float *gain_u, const float *c,
                     const float *d, const float *v_peak, float h, float hk004, float k1,
                     double t0, double dt, double t_max, double sigma2, double i_max,
                     int32_t two_threads_min);
void nh_hand_free(nh_hand *h);
int32_t nh_hand_start_worker(nh_hand *h);
int64_t nh_hand_push(nh_hand *h, int32_t source, int64_t n, const double *times,
                     const double *values, int64_t current_step);
int64_t nh_hand_run(nh_hand *h, int64_t start, int64_t n_steps, int32_t threads,
                    int32_t *threads_used);
void nh_hand_take(nh_hand *h, int32_t *neuron, int64_t *step, double *time_s);
void nh_hand_currents(nh_hand *h, int32_t source, int64_t n, const double *times,
                      const double *values, float *out);
void nh_hand_force_portable(int32_t on);
"""

ffibuilder = FFI()
ffibuilder.cdef(CDEF)
# exp64.py defines the constants of the thermoreceptors' exp; hand.c gets them from there
_EXP_CONSTANTS = runpy.run_path(str(_HERE / "exp64.py"))["c_constants"]()
ffibuilder.set_source(
    "neurohand._receptors",
    _EXP_CONSTANTS
    + "\n".join((_HERE.parent / "csrc" / name).read_text() for name in ("receptors.c", "hand.c")),
    extra_compile_args=["-O3", "-std=gnu99", "-ffp-contract=off"],
    libraries=["m", "pthread"],
)

if __name__ == "__main__":
    ffibuilder.compile(verbose=True)
