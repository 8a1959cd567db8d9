/* The decoder rollout of hmp_ros.model.fused_decoder, forward only, in one call.
 *
 * Why: at the online solver's batch sizes (1 to 8 rows) a step of the rollout
 * is a few small matrix products and a dozen element-wise operations; run as
 * separate torch operations, dispatching them costs about as much as the
 * products (README, "Real time"). Here a whole rollout is one loop with the
 * weights packed once into panels of 16 outputs, so each step streams every
 * weight once for all batch rows and the gates are computed in registers.
 *
 * Same function as fused_decoder._forward_loop (tested to float rounding):
 *   u_0 = v_0 + delta_0, s_0 = s + u_0;
 *   step k >= 1: GRU layers on x = (s_{k-1}, u_{k-1}), v_k = W_out h_L + b_out
 *   (+ u_{k-1} or v_{k-1} with the velocity skip), u_k = v_k + delta_k,
 *   s_k = s_{k-1} + u_k;
 *   the states written are s + cumsum(u), as the torch loop returns them.
 * GRU cell (PyTorch's convention): r, z = sigmoid(gi + gh) on the first 2H
 * rows, n = tanh(gi_n + r * gh_n), h' = n + z * (h - n).
 *
 * Built at run time by hmp_ros.model.native (cc -O3 -march=native); the
 * AVX2/FMA path is used where the compiler targets it, plain C elsewhere.
 */
#include <math.h>
#include <stddef.h>
#include <string.h>

#define PANEL 16     /* outputs per packed panel */
#define MAX_ROWS 6   /* batch rows per pass over a panel (registers) */
/* Rows per pass over the weights: two, each with split accumulators, ran
 * faster on the reference 2-core VM than up to six with one chain each (a
 * step's six 768 x 256 products at 5 rows: 477 against 621 us). */
#ifndef ROWS_PER_PASS
#define ROWS_PER_PASS 2
#endif

#if defined(__AVX2__) && defined(__FMA__)
#include <immintrin.h>
#define HMP_AVX2 1
#endif

/* W (n_out x n_in, row-major) -> panels: panel p holds rows 16p .. 16p+15 as
 * (n_in x 16), zero-padded past n_out. out must hold ceil(n_out/16)*16*n_in. */
void hmp_pack_panels(const float *w, int n_out, int n_in, float *out)
{
    int panels = (n_out + PANEL - 1) / PANEL;
    for (int p = 0; p < panels; ++p) {
        float *dst = out + (size_t)p * PANEL * n_in;
        for (int k = 0; k < n_in; ++k) {
            for (int j = 0; j < PANEL; ++j) {
                int row = p * PANEL + j;
                dst[(size_t)k * PANEL + j] = row < n_out ? w[(size_t)row * n_in + k] : 0.0f;
            }
        }
    }
}

/* y[b, :n_out] = bias + W x[b] for rows b < rows (<= MAX_ROWS); x row stride ldx;
 * bias NULL: none. */
static inline void panel_rows(const float *panels, const float *bias, int n_out, int n_in,
                              const float *x, int ldx, float *y, int ldy, int rows)
{
    int n_panels = (n_out + PANEL - 1) / PANEL;
    for (int p = 0; p < n_panels; ++p) {
        const float *w = panels + (size_t)p * PANEL * n_in;
        int j0 = p * PANEL;
        int width = n_out - j0 < PANEL ? n_out - j0 : PANEL;
#ifdef HMP_AVX2
        /* Each accumulator is a chain of dependent FMAs; with few rows the
         * chains are split over `split` interleaved k (summed at the end) so
         * that enough are in flight to hide the FMA latency. One split for
         * one and two rows: a row's sums are then formed in the same order
         * whatever else is in its batch, so its result is the same bits. */
        enum { SPLIT = 2 };
        __m256 acc[MAX_ROWS][2];
        __m256 part[2][SPLIT - 1][2];
        int split = rows <= 2 ? 2 : 1;
        for (int b = 0; b < rows; ++b) {
            acc[b][0] = _mm256_setzero_ps();
            acc[b][1] = _mm256_setzero_ps();
        }
        for (int b = 0; b < 2; ++b)
            for (int u = 0; u < SPLIT - 1; ++u)
                part[b][u][0] = part[b][u][1] = _mm256_setzero_ps();
        int k = 0;
        if (split > 1) {
            for (; k + split <= n_in; k += split) {
                for (int u = 0; u < split; ++u) {
                    __m256 w0 = _mm256_loadu_ps(w + (size_t)(k + u) * PANEL);
                    __m256 w1 = _mm256_loadu_ps(w + (size_t)(k + u) * PANEL + 8);
                    for (int b = 0; b < rows; ++b) {
                        __m256 xb = _mm256_broadcast_ss(x + (size_t)b * ldx + k + u);
                        if (u == 0) {
                            acc[b][0] = _mm256_fmadd_ps(w0, xb, acc[b][0]);
                            acc[b][1] = _mm256_fmadd_ps(w1, xb, acc[b][1]);
                        } else {
                            part[b][u - 1][0] = _mm256_fmadd_ps(w0, xb, part[b][u - 1][0]);
                            part[b][u - 1][1] = _mm256_fmadd_ps(w1, xb, part[b][u - 1][1]);
                        }
                    }
                }
            }
            for (int b = 0; b < rows; ++b)
                for (int u = 0; u < split - 1; ++u) {
                    acc[b][0] = _mm256_add_ps(acc[b][0], part[b][u][0]);
                    acc[b][1] = _mm256_add_ps(acc[b][1], part[b][u][1]);
                }
        }
        for (; k < n_in; ++k) {
            __m256 w0 = _mm256_loadu_ps(w + (size_t)k * PANEL);
            __m256 w1 = _mm256_loadu_ps(w + (size_t)k * PANEL + 8);
            for (int b = 0; b < rows; ++b) {
                __m256 xb = _mm256_broadcast_ss(x + (size_t)b * ldx + k);
                acc[b][0] = _mm256_fmadd_ps(w0, xb, acc[b][0]);
                acc[b][1] = _mm256_fmadd_ps(w1, xb, acc[b][1]);
            }
        }
        for (int b = 0; b < rows; ++b) {
            float tmp[PANEL];
            _mm256_storeu_ps(tmp, acc[b][0]);
            _mm256_storeu_ps(tmp + 8, acc[b][1]);
            float *yb = y + (size_t)b * ldy + j0;
            for (int j = 0; j < width; ++j)
                yb[j] = bias ? tmp[j] + bias[j0 + j] : tmp[j];
        }
#else
        float acc[MAX_ROWS][PANEL];
        memset(acc, 0, sizeof acc);
        for (int k = 0; k < n_in; ++k) {
            const float *wk = w + (size_t)k * PANEL;
            for (int b = 0; b < rows; ++b) {
                float xb = x[(size_t)b * ldx + k];
                for (int j = 0; j < PANEL; ++j)
                    acc[b][j] += wk[j] * xb;
            }
        }
        for (int b = 0; b < rows; ++b) {
            float *yb = y + (size_t)b * ldy + j0;
            for (int j = 0; j < width; ++j)
                yb[j] = bias ? acc[b][j] + bias[j0 + j] : acc[b][j];
        }
#endif
    }
}

/* The row counts are constants in each case, so the compiler keeps the
 * accumulators in registers. */
static void panel_product(const float *panels, const float *bias, int n_out, int n_in,
                          const float *x, int ldx, float *y, int ldy, int batch)
{
    for (int b0 = 0; b0 < batch; b0 += ROWS_PER_PASS) {
        int rows = batch - b0 < ROWS_PER_PASS ? batch - b0 : ROWS_PER_PASS;
        const float *xb = x + (size_t)b0 * ldx;
        float *yb = y + (size_t)b0 * ldy;
        switch (rows) {
        case 1: panel_rows(panels, bias, n_out, n_in, xb, ldx, yb, ldy, 1); break;
        case 2: panel_rows(panels, bias, n_out, n_in, xb, ldx, yb, ldy, 2); break;
        case 3: panel_rows(panels, bias, n_out, n_in, xb, ldx, yb, ldy, 3); break;
        case 4: panel_rows(panels, bias, n_out, n_in, xb, ldx, yb, ldy, 4); break;
        case 5: panel_rows(panels, bias, n_out, n_in, xb, ldx, yb, ldy, 5); break;
        default: panel_rows(panels, bias, n_out, n_in, xb, ldx, yb, ldy, 6); break;
        }
    }
}

#ifdef HMP_AVX2
/* exp(x) for float lanes: x = n ln2 + r, |r| <= ln2 / 2, exp(r) by its Taylor
 * series to r^7 (truncation below 2e-8 relative), times 2^n by the exponent
 * bits; x is clamped to where floats hold exp(x) (a NaN stays NaN). */
static inline __m256 exp_lanes(__m256 x)
{
    /* x second: max/min return their second operand for a NaN, so NaN stays NaN */
    x = _mm256_min_ps(_mm256_set1_ps(88.0f), _mm256_max_ps(_mm256_set1_ps(-87.0f), x));
    __m256 n = _mm256_round_ps(_mm256_mul_ps(x, _mm256_set1_ps(1.44269504088896341f)),
                               _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC);
    /* r = x - n ln2, ln2 split in two for precision */
    __m256 r = _mm256_fnmadd_ps(n, _mm256_set1_ps(0.693145751953125f), x);
    r = _mm256_fnmadd_ps(n, _mm256_set1_ps(1.428606765330187e-06f), r);
    __m256 p = _mm256_set1_ps(1.0f / 5040.0f);
    p = _mm256_fmadd_ps(p, r, _mm256_set1_ps(1.0f / 720.0f));
    p = _mm256_fmadd_ps(p, r, _mm256_set1_ps(1.0f / 120.0f));
    p = _mm256_fmadd_ps(p, r, _mm256_set1_ps(1.0f / 24.0f));
    p = _mm256_fmadd_ps(p, r, _mm256_set1_ps(1.0f / 6.0f));
    p = _mm256_fmadd_ps(p, r, _mm256_set1_ps(0.5f));
    p = _mm256_fmadd_ps(p, r, _mm256_set1_ps(1.0f));
    p = _mm256_fmadd_ps(p, r, _mm256_set1_ps(1.0f));
    __m256i bits = _mm256_slli_epi32(_mm256_add_epi32(_mm256_cvtps_epi32(n), _mm256_set1_epi32(127)), 23);
    return _mm256_mul_ps(p, _mm256_castsi256_ps(bits));
}

static inline __m256 sigmoid_lanes(__m256 x)
{
    __m256 one = _mm256_set1_ps(1.0f);
    return _mm256_div_ps(one, _mm256_add_ps(one, exp_lanes(_mm256_sub_ps(_mm256_setzero_ps(), x))));
}

/* tanh(x) = 1 - 2 / (exp(2x) + 1): exact at both tails, absolute error ~1e-7 near 0. */
static inline __m256 tanh_lanes(__m256 x)
{
    __m256 one = _mm256_set1_ps(1.0f);
    __m256 e = exp_lanes(_mm256_add_ps(x, x));
    return _mm256_sub_ps(one, _mm256_div_ps(_mm256_set1_ps(2.0f), _mm256_add_ps(e, one)));
}
#endif

static inline float sigmoid1(float x) { return 1.0f / (1.0f + expf(-x)); }

/* One GRU cell for `batch` rows, in place on h (batch x H); gi, gh: batch x 3H.
 * keep (or NULL): 5 x batch x H floats, filled with h_prev, r, z, n and
 * gh_n = W_hn h + b_hn, what the backward pass needs. */
static void gru_gates(const float *gi, const float *gh, float *h, int batch, int n_h, float *keep)
{
    size_t plane = (size_t)batch * n_h;
    for (int b = 0; b < batch; ++b) {
        const float *gib = gi + (size_t)b * 3 * n_h;
        const float *ghb = gh + (size_t)b * 3 * n_h;
        float *hb = h + (size_t)b * n_h;
        float *kb = keep ? keep + (size_t)b * n_h : NULL;
        int j = 0;
#ifdef HMP_AVX2
        for (; j + 8 <= n_h; j += 8) {
            __m256 r = sigmoid_lanes(_mm256_add_ps(_mm256_loadu_ps(gib + j), _mm256_loadu_ps(ghb + j)));
            __m256 z = sigmoid_lanes(_mm256_add_ps(_mm256_loadu_ps(gib + n_h + j),
                                                   _mm256_loadu_ps(ghb + n_h + j)));
            __m256 ghn = _mm256_loadu_ps(ghb + 2 * n_h + j);
            __m256 n = tanh_lanes(_mm256_fmadd_ps(r, ghn, _mm256_loadu_ps(gib + 2 * n_h + j)));
            __m256 hv = _mm256_loadu_ps(hb + j);
            if (kb) {
                _mm256_storeu_ps(kb + j, hv);
                _mm256_storeu_ps(kb + plane + j, r);
                _mm256_storeu_ps(kb + 2 * plane + j, z);
                _mm256_storeu_ps(kb + 3 * plane + j, n);
                _mm256_storeu_ps(kb + 4 * plane + j, ghn);
            }
            _mm256_storeu_ps(hb + j, _mm256_fmadd_ps(z, _mm256_sub_ps(hv, n), n));
        }
#endif
        for (; j < n_h; ++j) {
            float r = sigmoid1(gib[j] + ghb[j]);
            float z = sigmoid1(gib[n_h + j] + ghb[n_h + j]);
            float ghn = ghb[2 * n_h + j];
            float n = tanhf(gib[2 * n_h + j] + r * ghn);
            if (kb) {
                kb[j] = hb[j];
                kb[plane + j] = r;
                kb[2 * plane + j] = z;
                kb[3 * plane + j] = n;
                kb[4 * plane + j] = ghn;
            }
            hb[j] = n + z * (hb[j] - n);
        }
    }
}

/* Bytes of workspace hmp_rollout needs. */
size_t hmp_rollout_workspace(int batch, int layers, int n_h, int dim)
{
    /* x (batch x 2 dim), gi and gh (batch x 3H each), h (layers x batch x H),
     * velocity, fed, state, total (batch x dim each) */
    size_t floats = (size_t)batch * 2 * dim + 2 * (size_t)batch * 3 * n_h
                    + (size_t)layers * batch * n_h + 4 * (size_t)batch * dim;
    return floats * sizeof(float);
}

/* Floats of the keep buffer of hmp_rollout for these sizes. */
size_t hmp_rollout_keep(int batch, int horizon, int layers, int n_h)
{
    return horizon > 1 ? (size_t)layers * (horizon - 1) * 5 * batch * n_h : 0;
}

/* states (batch x horizon x dim) of the rollout; delta (batch x horizon x dim)
 * or NULL. w_ih[i]: packed (3H x in_i), in_0 = 2 dim; w_hh[i]: packed (3H x H);
 * w_out: packed (dim x H). hidden: layers x batch x H, contiguous. keep (or
 * NULL): hmp_rollout_keep floats, for hmp_rollout_backward; layer i's cell at
 * step k >= 1 fills block (i * (horizon - 1) + k - 1). */
int hmp_rollout(int batch, int horizon, int layers, int n_h, int dim,
                const float *last_state, const float *first_velocity, const float *hidden,
                const float *delta, const float *const *w_ih, const float *const *w_hh,
                const float *const *b_ih, const float *const *b_hh,
                const float *w_out, const float *b_out, int velocity_skip, int delta_persists,
                float *states, float *workspace, float *keep)
{
    if (batch < 1 || horizon < 1 || layers < 1 || n_h < 1 || dim < 1)
        return -1;
    float *x = workspace;
    float *gi = x + (size_t)batch * 2 * dim;
    float *gh = gi + (size_t)batch * 3 * n_h;
    float *h = gh + (size_t)batch * 3 * n_h;
    float *velocity = h + (size_t)layers * batch * n_h;
    float *fed = velocity + (size_t)batch * dim;
    float *state = fed + (size_t)batch * dim;
    float *total = state + (size_t)batch * dim;
    memcpy(h, hidden, (size_t)layers * batch * n_h * sizeof(float));
    for (int b = 0; b < batch; ++b) {
        for (int d = 0; d < dim; ++d) {
            size_t i = (size_t)b * dim + d;
            float v = first_velocity[i];
            float u = delta ? v + delta[(size_t)b * horizon * dim + d] : v;
            velocity[i] = v;
            fed[i] = u;
            state[i] = last_state[i] + u;
            total[i] = u;
            states[(size_t)b * horizon * dim + d] = last_state[i] + u;
        }
    }
    for (int k = 1; k < horizon; ++k) {
        for (int b = 0; b < batch; ++b) {
            memcpy(x + (size_t)b * 2 * dim, state + (size_t)b * dim, dim * sizeof(float));
            memcpy(x + (size_t)b * 2 * dim + dim, fed + (size_t)b * dim, dim * sizeof(float));
        }
        for (int i = 0; i < layers; ++i) {
            float *hi = h + (size_t)i * batch * n_h;
            const float *inp = i == 0 ? x : h + (size_t)(i - 1) * batch * n_h;
            int n_in = i == 0 ? 2 * dim : n_h;
            panel_product(w_ih[i], b_ih[i], 3 * n_h, n_in, inp, n_in, gi, 3 * n_h, batch);
            panel_product(w_hh[i], b_hh[i], 3 * n_h, n_h, hi, n_h, gh, 3 * n_h, batch);
            float *kept = keep ? keep + ((size_t)i * (horizon - 1) + k - 1) * 5 * batch * n_h : NULL;
            gru_gates(gi, gh, hi, batch, n_h, kept);
        }
        /* v_k into gi's first batch x dim floats, then the skip */
        float *v = gi;
        panel_product(w_out, b_out, dim, n_h, h + (size_t)(layers - 1) * batch * n_h, n_h,
                      v, dim, batch);
        for (int b = 0; b < batch; ++b) {
            for (int d = 0; d < dim; ++d) {
                size_t i = (size_t)b * dim + d;
                float vk = v[i];
                if (velocity_skip)
                    vk += delta_persists ? fed[i] : velocity[i];
                float u = delta ? vk + delta[((size_t)b * horizon + k) * dim + d] : vk;
                velocity[i] = vk;
                fed[i] = u;
                state[i] += u;
                total[i] += u;
                states[((size_t)b * horizon + k) * dim + d] = last_state[i] + total[i];
            }
        }
    }
    return 0;
}

/* Floats of workspace hmp_rollout_backward needs. */
size_t hmp_backward_workspace(int batch, int layers, int n_h, int dim)
{
    /* carry_s, carry_u, carry_v, g_v (batch x dim); g_next (batch x max(H, 2 dim));
     * g, d_gi, d_gh (batch x 3H, g uses H of them); carry_h (layers x batch x H);
     * product (batch x max(H, 2 dim)) */
    int wide = n_h > 2 * dim ? n_h : 2 * dim;
    return 4 * (size_t)batch * dim + 2 * (size_t)batch * wide + 3 * (size_t)batch * 3 * n_h
           + (size_t)layers * batch * n_h;
}

/* d loss / d delta (batch x horizon x dim) from d loss / d states, through
 * the rollout whose keep buffer is given (the reverse of hmp_rollout, as
 * fused_decoder._backward_loop computes it). Transposed weights, packed:
 * w_ih_t[i] (in_i x 3H), w_hh_t[i] (H x 3H), w_out_t (H x dim). */
int hmp_rollout_backward(int batch, int horizon, int layers, int n_h, int dim,
                         const float *grad_states, const float *keep,
                         const float *const *w_ih_t, const float *const *w_hh_t,
                         const float *w_out_t, int velocity_skip, int delta_persists,
                         float *grad_delta, float *workspace)
{
    if (batch < 1 || horizon < 1 || layers < 1 || n_h < 1 || dim < 1)
        return -1;
    int skip_u = velocity_skip && delta_persists;
    int skip_v = velocity_skip && !delta_persists;
    int wide = n_h > 2 * dim ? n_h : 2 * dim;
    size_t bd = (size_t)batch * dim, bh = (size_t)batch * n_h;
    float *carry_s = workspace;
    float *carry_u = carry_s + bd;
    float *carry_v = carry_u + bd;
    float *g_v = carry_v + bd;
    float *g_next = g_v + bd;
    float *product = g_next + (size_t)batch * wide;
    float *g = product + (size_t)batch * wide;
    float *d_gi = g + (size_t)batch * 3 * n_h;
    float *d_gh = d_gi + (size_t)batch * 3 * n_h;
    float *carry_h = d_gh + (size_t)batch * 3 * n_h;
    memset(carry_s, 0, 3 * bd * sizeof(float));
    memset(carry_h, 0, (size_t)layers * bh * sizeof(float));
    for (int k = horizon - 1; k >= 0; --k) {
        for (size_t i = 0; i < bd; ++i) {
            size_t b = i / dim, d = i % dim;
            size_t at = (b * horizon + k) * dim + d;
            float gs = grad_states[at] + carry_s[i];
            float gu = gs + carry_u[i];
            grad_delta[at] = gu;
            carry_s[i] = gs;           /* g_s, until carry_s is formed below */
            g_v[i] = skip_v ? gu + carry_v[i] : gu;
        }
        if (k == 0)
            break;
        /* g_next = W_out^T g_v: (batch x H) */
        panel_product(w_out_t, NULL, n_h, dim, g_v, dim, g_next, n_h, batch);
        for (int i = layers - 1; i >= 0; --i) {
            const float *kept = keep + ((size_t)i * (horizon - 1) + k - 1) * 5 * bh;
            const float *h_prev = kept, *r = kept + bh, *z = kept + 2 * bh;
            const float *n = kept + 3 * bh, *ghn = kept + 4 * bh;
            float *ch = carry_h + (size_t)i * bh;
            for (int b = 0; b < batch; ++b) {
                for (int j = 0; j < n_h; ++j) {
                    size_t e = (size_t)b * n_h + j;
                    float gg = g_next[e] + ch[e];
                    float zz = z[e], rr = r[e], nn = n[e];
                    float d_an = gg * (1.0f - zz) * (1.0f - nn * nn);
                    float d_r = d_an * ghn[e] * rr * (1.0f - rr);
                    float d_z = gg * (h_prev[e] - nn) * zz * (1.0f - zz);
                    float *dgi = d_gi + (size_t)b * 3 * n_h;
                    float *dgh = d_gh + (size_t)b * 3 * n_h;
                    dgi[j] = d_r;
                    dgi[n_h + j] = d_z;
                    dgi[2 * n_h + j] = d_an;
                    dgh[j] = d_r;
                    dgh[n_h + j] = d_z;
                    dgh[2 * n_h + j] = d_an * rr;
                    g[e] = gg * zz;
                }
            }
            /* carry_h = g z + W_hh^T [d_r, d_z, d_an r] */
            panel_product(w_hh_t[i], NULL, n_h, 3 * n_h, d_gh, 3 * n_h, product, n_h, batch);
            for (size_t e = 0; e < bh; ++e)
                ch[e] = g[e] + product[e];
            /* g_next = W_ih^T [d_r, d_z, d_an]: the adjoint of this layer's input */
            int n_in = i == 0 ? 2 * dim : n_h;
            panel_product(w_ih_t[i], NULL, n_in, 3 * n_h, d_gi, 3 * n_h, g_next, n_in, batch);
        }
        /* g_next = d loss / d x_k, x_k = (s_{k-1}, u_{k-1}) */
        for (size_t i = 0; i < bd; ++i) {
            size_t b = i / dim, d = i % dim;
            const float *gx = g_next + b * 2 * dim;
            carry_s[i] = carry_s[i] + gx[d];
            carry_u[i] = skip_u ? gx[dim + d] + g_v[i] : gx[dim + d];
            carry_v[i] = g_v[i];
        }
    }
    return 0;
}
