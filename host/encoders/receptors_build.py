"""cffi build script of neurohand._receptors, two C units with one header (csrc/receptors.h):
csrc/receptors.c, the Izhikevich kernel every receptor neuron of the host runs and the
material task's differentiator neuron, and csrc/currents.c, a source's samples -> the
receptors' input currents (currents.py).

Run by setuptools (cffi_modules in setup.py) during `pip install`. -ffp-contract=off keeps
every multiply and add separate, as numpy computes them, so C and the numpy reference give
the same spikes bit for bit.
"""

import os
from pathlib import Path

from cffi import FFI

_CSRC = Path(__file__).resolve().parent.parent / "csrc"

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
int64_t nh_sample_steps(int64_t n, const double *times, double t0_s, double dt_ms,
                        int64_t current_step, int64_t *out);
void nh_currents(int64_t n, const double *times, const double *values, int32_t n_channels,
                 int32_t n_neurons, const int32_t *kind, const int32_t *column,
                 const double *gain, double min_interval, double t_max, double sigma2,
                 double i_max, const double *exp_constants, int32_t exp_degree,
                 double *previous, int32_t *has_previous, float *out);
"""

ffibuilder = FFI()
ffibuilder.cdef(CDEF)
ffibuilder.set_source(
    "neurohand._receptors",
    '#include "receptors.h"\n',
    # relative to the working folder: setuptools refuses absolute paths in an sdist
    sources=[os.path.relpath(_CSRC / name) for name in ("receptors.c", "currents.c")],
    include_dirs=[os.path.relpath(_CSRC)],
    extra_compile_args=["-O3", "-std=gnu99", "-ffp-contract=off"],
    libraries=["m"],
)

if __name__ == "__main__":
    ffibuilder.compile(verbose=True)
