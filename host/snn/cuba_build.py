"""cffi build script of neurohand._cuba, the CUBA-LIF neuron kernel (csrc/cuba.c).

Run by setuptools (cffi_modules in setup.py) during `pip install`. -ffp-contract=off keeps
every multiply and add separate, as torch computes them, so the C forward and the torch
reference (snn/reference.py) give the same states and spikes bit for bit.
"""

from pathlib import Path

from cffi import FFI

_HERE = Path(__file__).resolve().parent

CDEF = """
void nh_cuba_forward(int64_t batch, int64_t steps, int64_t n, const float *x,
                     const float *keep_u, const float *keep_v, float theta,
                     float *u_state, float *v_state, float *s, float *u_out, float *v_out);
void nh_cuba_fixed_forward(int64_t batch, int64_t steps, int64_t n, const float *x,
                           int64_t keep_u, int64_t keep_v, int64_t limit, int64_t *u_state,
                           int64_t *v_state, float *s, float *v_out);
void nh_cuba_backward(int64_t batch, int64_t steps, int64_t n, const float *grad_s,
                      const float *v_pre, const float *s, const float *u, const float *u0,
                      const float *v0, const float *keep_u, const float *keep_v, float theta,
                      float inv_tau, float rho_peak, float *grad_x, float *grad_u0,
                      float *grad_v0, double *grad_alpha_u, double *grad_alpha_v,
                      float *gu, float *gv);
"""

ffibuilder = FFI()
ffibuilder.cdef(CDEF)
ffibuilder.set_source(
    "neurohand._cuba",
    (_HERE.parent / "csrc" / "cuba.c").read_text(),
    extra_compile_args=["-O3", "-std=gnu99", "-ffp-contract=off"],
    libraries=["m"],
)

if __name__ == "__main__":
    ffibuilder.compile(verbose=True)
