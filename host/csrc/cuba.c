/* CUBA-LIF neurons of the spiking classifier: the recurrence forward and its surrogate-
 * gradient backward, fused over time. The equations, their order and the gradient chain are
 * stated in host/snn/cuba.py; host/snn/reference.py is the plain torch statement that this
 * code must match: the forward bit for bit (float32, the same operations in the same order,
 * no fused multiply-adds: built with -ffp-contract=off), the backward to float rounding (the
 * exponential of the surrogate is computed here by a polynomial, torch uses its own).
 * nh_cuba_fixed_forward is lava-dl's integer forward (host/snn/fixed.py), which must equal
 * fixed.cuba_fixed exactly; its voltages feed the same backward.
 *
 * Layout: every (batch, steps, n) array is row-major with the n neurons of one step
 * contiguous, i.e. element (b, t, i) at ((b * steps) + t) * n + i; per-sample states are
 * (batch, n); per-neuron parameters are (n). The loops run neurons innermost, so the
 * compiler vectorises them (an AVX2 clone is picked at load time where the CPU has it). */

#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__)
#define NH_CLONES __attribute__((target_clones("avx2", "default")))
#else
#define NH_CLONES
#endif

/* exp(-a) for a >= 0 (Cephes' single-precision polynomial, relative error about 1e-7).
 * Branch-free, so the loops that call it vectorise; a is clamped to 87 (through its bits,
 * which order like the values for a >= 0), so the result never underflows below exp(-87). */
static inline float exp_neg(float a) {
    int32_t bits;
    memcpy(&bits, &a, sizeof bits);
    bits = bits < 0x42ae0000 ? bits : 0x42ae0000; /* 87.0f */
    memcpy(&a, &bits, sizeof a);
    float x = -a;
    int32_t k = (int32_t)(x * 1.44269504088896341f - 0.5f); /* nearest, since x <= 0 */
    float n = (float)k;
    float r = x - n * 0.693359375f;
    r = r - n * -2.12194440e-4f;
    float p = 1.9875691500e-4f;
    p = p * r + 1.3981999507e-3f;
    p = p * r + 8.3334519073e-3f;
    p = p * r + 4.1665795894e-2f;
    p = p * r + 1.6666665459e-1f;
    p = p * r + 5.0000001201e-1f;
    p = p * (r * r) + r + 1.0f;
    bits = (k + 127) << 23;
    float scale;
    memcpy(&scale, &bits, sizeof scale);
    return p * scale;
}

/* Forward over `steps` steps of batch x n neurons. u_state, v_state: (batch, n) initial
 * current and (post-reset) voltage, overwritten with the final ones. Writes s (spikes, 0/1),
 * v_out (voltage before the reset) and, when u_out is not NULL, u_out (current). */
NH_CLONES
void nh_cuba_forward(int64_t batch, int64_t steps, int64_t n, const float *restrict x,
                     const float *restrict keep_u, const float *restrict keep_v, float theta,
                     float *restrict u_state, float *restrict v_state, float *restrict s,
                     float *restrict u_out, float *restrict v_out) {
    for (int64_t b = 0; b < batch; b++) {
        float *restrict us = u_state + b * n;
        float *restrict vs = v_state + b * n;
        for (int64_t t = 0; t < steps; t++) {
            size_t off = ((size_t)b * (size_t)steps + (size_t)t) * (size_t)n;
            const float *restrict xt = x + off;
            float *restrict st = s + off;
            float *restrict vt = v_out + off;
            for (int64_t i = 0; i < n; i++) {
                float u = keep_u[i] * us[i] + xt[i];
                float v = keep_v[i] * vs[i] + u;
                int fired = v > theta; /* strictly above, as lava-dl */
                us[i] = u;
                vt[i] = v;
                st[i] = fired ? 1.0f : 0.0f;
                vs[i] = fired ? 0.0f : v;
            }
            if (u_out != NULL) {
                float *restrict ut = u_out + off;
                for (int64_t i = 0; i < n; i++) ut[i] = us[i];
            }
        }
    }
}

/* lava-dl's integer forward, as host/snn/fixed.py states it (fixed.cuba_fixed is the torch
 * statement this must equal exactly), over `steps` steps of batch x n neurons:
 *     X = trunc(4096 x)     the product in float32 (exact: a power of two), then truncated
 *     U = shr(U keep_u) + X;   V = shr(Vhat keep_v) + U;   S = V > limit;   Vhat = S ? 0 : V
 * with shr(p) = p / 4096: C's division truncates toward zero, which is sign(p) (|p| >> 12).
 * keep_u, keep_v: 4096 - round(4096 alpha); limit: 64 trunc(64 theta). In int64: the
 * products cannot overflow for |U|, |V| < 2^50. u_state, v_state (batch, n): U and Vhat in
 * units of 1/4096, overwritten with the final ones. Writes s (spikes, 0/1) and v_out, the
 * voltage before the reset in real units, V / 4096 (exact in float for |V| < 2^24), which
 * the surrogate backward (nh_cuba_backward) reads. */
NH_CLONES
void nh_cuba_fixed_forward(int64_t batch, int64_t steps, int64_t n, const float *restrict x,
                           int64_t keep_u, int64_t keep_v, int64_t limit,
                           int64_t *restrict u_state, int64_t *restrict v_state,
                           float *restrict s, float *restrict v_out) {
    for (int64_t b = 0; b < batch; b++) {
        int64_t *restrict us = u_state + b * n;
        int64_t *restrict vs = v_state + b * n;
        for (int64_t t = 0; t < steps; t++) {
            size_t off = ((size_t)b * (size_t)steps + (size_t)t) * (size_t)n;
            const float *restrict xt = x + off;
            float *restrict st = s + off;
            float *restrict vt = v_out + off;
            for (int64_t i = 0; i < n; i++) {
                int64_t u = us[i] * keep_u / 4096 + (int64_t)(xt[i] * 4096.0f);
                int64_t v = vs[i] * keep_v / 4096 + u;
                int fired = v > limit;
                us[i] = u;
                vs[i] = fired ? 0 : v;
                st[i] = fired ? 1.0f : 0.0f;
                vt[i] = (float)v * (1.0f / 4096.0f);
            }
        }
    }
}

/* Backward. grad_s: dL/ds, (batch, steps, n); v_pre, s: the forward's voltage before reset
 * and spikes. rho(v) = rho_peak exp(-|v - theta| inv_tau). Reverse filters, t = steps-1..0:
 *     gv = keep_v gv + rho(v[t]) grad_s[t];   gu = keep_u gu + gv;   grad_x[t] = gu
 * then grad_u0 = keep_u gu, grad_v0 = keep_v gv (batch, n), with gu, gv at t = 0.
 * When grad_alpha_u (n, double) is not NULL it accumulates -sum_{b,t} gu[t] u[t-1] (u needed,
 * u[-1] = u0); grad_alpha_v likewise -sum gv[t] vhat[t-1] with vhat = v_pre (1 - s) the
 * post-reset voltage and vhat[-1] = v0. gu, gv: scratch of n floats. */
NH_CLONES
void nh_cuba_backward(int64_t batch, int64_t steps, int64_t n, const float *restrict grad_s,
                      const float *restrict v_pre, const float *restrict s,
                      const float *restrict u, const float *restrict u0,
                      const float *restrict v0, const float *restrict keep_u,
                      const float *restrict keep_v, float theta, float inv_tau, float rho_peak,
                      float *restrict grad_x, float *restrict grad_u0, float *restrict grad_v0,
                      double *restrict grad_alpha_u, double *restrict grad_alpha_v,
                      float *restrict gu, float *restrict gv) {
    for (int64_t b = 0; b < batch; b++) {
        for (int64_t i = 0; i < n; i++) gu[i] = gv[i] = 0.0f;
        for (int64_t t = steps - 1; t >= 0; t--) {
            size_t off = ((size_t)b * (size_t)steps + (size_t)t) * (size_t)n;
            const float *restrict gst = grad_s + off;
            const float *restrict vt = v_pre + off;
            float *restrict gxt = grad_x + off;
            for (int64_t i = 0; i < n; i++) {
                float rho = exp_neg(fabsf(vt[i] - theta) * inv_tau) * rho_peak;
                float g_v = keep_v[i] * gv[i] + rho * gst[i];
                float g_u = keep_u[i] * gu[i] + g_v;
                gv[i] = g_v;
                gu[i] = g_u;
                gxt[i] = g_u;
            }
            if (grad_alpha_u != NULL) {
                const float *restrict prev = t > 0 ? u + off - n : u0 + b * n;
                for (int64_t i = 0; i < n; i++) grad_alpha_u[i] -= (double)gu[i] * prev[i];
            }
            if (grad_alpha_v != NULL) {
                if (t > 0) {
                    const float *restrict vp = v_pre + off - n, *restrict sp = s + off - n;
                    for (int64_t i = 0; i < n; i++)
                        grad_alpha_v[i] -= (double)gv[i] * (vp[i] * (1.0f - sp[i]));
                } else {
                    const float *restrict prev = v0 + b * n;
                    for (int64_t i = 0; i < n; i++) grad_alpha_v[i] -= (double)gv[i] * prev[i];
                }
            }
        }
        for (int64_t i = 0; i < n; i++) {
            grad_u0[b * n + i] = keep_u[i] * gu[i];
            grad_v0[b * n + i] = keep_v[i] * gv[i];
        }
    }
}
