#include <immintrin.h>
#include <stdint.h>
#include <math.h>
/* A hand-vectorised bf16 swish, in place, for docs/bench/swish_avx512.py (AVX-512F and
   AVX512-BF16; not used by the project): x * sigmoid(x) = x / (1 + exp(-x)), the exponential
   range-reduced (-x = n ln2 + f, |f| <= ln2/2) to a degree-6 polynomial and scalef, 16 values
   per step, rounded to bf16 by the native conversion. use_rcp: a reciprocal estimate with one
   Newton step instead of the division. */
static inline __m512 exp_ps(__m512 y) {
    const __m512 log2e = _mm512_set1_ps(1.44269504088896341f);
    const __m512 ln2hi = _mm512_set1_ps(0.693359375f), ln2lo = _mm512_set1_ps(-2.12194440e-4f);
    y = _mm512_min_ps(_mm512_max_ps(y, _mm512_set1_ps(-104.0f)), _mm512_set1_ps(104.0f));
    __m512 n = _mm512_roundscale_ps(_mm512_mul_ps(y, log2e), _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC);
    __m512 f = _mm512_fnmadd_ps(n, ln2hi, y);
    f = _mm512_fnmadd_ps(n, ln2lo, f);
    __m512 p = _mm512_set1_ps(1.0f/720);
    p = _mm512_fmadd_ps(p, f, _mm512_set1_ps(1.0f/120));
    p = _mm512_fmadd_ps(p, f, _mm512_set1_ps(1.0f/24));
    p = _mm512_fmadd_ps(p, f, _mm512_set1_ps(1.0f/6));
    p = _mm512_fmadd_ps(p, f, _mm512_set1_ps(0.5f));
    p = _mm512_fmadd_ps(p, f, _mm512_set1_ps(1.0f));
    p = _mm512_fmadd_ps(p, f, _mm512_set1_ps(1.0f));
    return _mm512_scalef_ps(p, n);
}
void swish_bf16(uint16_t *x, int64_t n, int use_rcp) {
    int64_t i = 0;
    const __m512 one = _mm512_set1_ps(1.0f);
    for (; i + 16 <= n; i += 16) {
        __m256i raw = _mm256_loadu_si256((const __m256i *)(x + i));
        __m512 v = _mm512_castsi512_ps(_mm512_slli_epi32(_mm512_cvtepu16_epi32(raw), 16));
        __m512 d = _mm512_add_ps(one, exp_ps(_mm512_sub_ps(_mm512_setzero_ps(), v)));
        __m512 s;
        if (use_rcp) {
            __m512 r = _mm512_rcp14_ps(d);
            r = _mm512_mul_ps(r, _mm512_fnmadd_ps(d, r, _mm512_set1_ps(2.0f)));
            s = _mm512_mul_ps(v, r);
        } else s = _mm512_div_ps(v, d);
        __m256bh b = _mm512_cvtneps_pbh(s);
        _mm256_storeu_si256((__m256i *)(x + i), (__m256i)b);
    }
    for (; i < n; ++i) {  /* tail: scalar, same formula via expf */
        uint32_t u = (uint32_t)x[i] << 16; float v; __builtin_memcpy(&v, &u, 4);
        float s = v / (1.0f + expf(-v));
        uint32_t w; __builtin_memcpy(&w, &s, 4);
        if (isnan(s)) w = 0x7fc00000u; else w += 0x7fffu + ((w >> 16) & 1u);
        x[i] = (uint16_t)(w >> 16);
    }
}
