// Block transposes for copying column-major tiles into row-major images.
//
// Each function copies a square block: element (i, k) of the output, at
// out[i * out_stride + k], is element (k, i) of the input, at
// in[k * in_stride + i]. With SSE2 (every x86-64) they work in registers: 16
// bytes by four rounds of the perfect shuffle (interleaving rows k and k + 8
// four times transposes a 16 x 16 matrix; Knuth, TAOCP 4A, 7.1.3), 4 floats by
// the shuffles of _MM_TRANSPOSE4_PS. Elsewhere they are plain loops.
#pragma once

#include <cstddef>
#include <cstdint>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

namespace perspective {

// With `marks`, also writes there (at the same offsets as `out`) 0 where an
// element equals `flag` and 255 elsewhere: a mask of the transposed block.
inline void transpose_16x16(const std::uint8_t* in, std::size_t in_stride, std::uint8_t* out, std::size_t out_stride,
                            std::uint8_t* marks = nullptr, std::uint8_t flag = 0) {
#if defined(__SSE2__)
    __m128i x[16], y[16];
    for (int k = 0; k < 16; ++k) x[k] = _mm_loadu_si128(reinterpret_cast<const __m128i*>(in + k * in_stride));
    for (int round = 0; round < 4; ++round) {
        for (int i = 0; i < 8; ++i) {
            y[2 * i] = _mm_unpacklo_epi8(x[i], x[i + 8]);
            y[2 * i + 1] = _mm_unpackhi_epi8(x[i], x[i + 8]);
        }
        for (int i = 0; i < 16; ++i) x[i] = y[i];
    }
    for (int i = 0; i < 16; ++i) _mm_storeu_si128(reinterpret_cast<__m128i*>(out + i * out_stride), x[i]);
    if (marks) {
        const __m128i flags = _mm_set1_epi8(static_cast<char>(flag)), ones = _mm_set1_epi8(-1);
        for (int i = 0; i < 16; ++i) {
            const __m128i mark = _mm_andnot_si128(_mm_cmpeq_epi8(x[i], flags), ones);
            _mm_storeu_si128(reinterpret_cast<__m128i*>(marks + i * out_stride), mark);
        }
    }
#else
    for (int i = 0; i < 16; ++i) {
        for (int k = 0; k < 16; ++k) {
            const std::uint8_t value = in[k * in_stride + i];
            out[i * out_stride + k] = value;
            if (marks) marks[i * out_stride + k] = value == flag ? 0 : 255;
        }
    }
#endif
}

// With `stream` (every row of `out` 16-byte aligned), the rows are written with
// non-temporal stores, which do not first read the lines they write: for
// output that is not read again soon. store_fence() must follow before others
// read it.
inline void transpose_4x4(const float* in, std::size_t in_stride, float* out, std::size_t out_stride,
                          bool stream = false) {
#if defined(__SSE2__)
    __m128 a = _mm_loadu_ps(in);
    __m128 b = _mm_loadu_ps(in + in_stride);
    __m128 c = _mm_loadu_ps(in + 2 * in_stride);
    __m128 d = _mm_loadu_ps(in + 3 * in_stride);
    _MM_TRANSPOSE4_PS(a, b, c, d);
    if (stream) {
        _mm_stream_ps(out, a);
        _mm_stream_ps(out + out_stride, b);
        _mm_stream_ps(out + 2 * out_stride, c);
        _mm_stream_ps(out + 3 * out_stride, d);
        return;
    }
    _mm_storeu_ps(out, a);
    _mm_storeu_ps(out + out_stride, b);
    _mm_storeu_ps(out + 2 * out_stride, c);
    _mm_storeu_ps(out + 3 * out_stride, d);
#else
    (void)stream;
    for (int i = 0; i < 4; ++i) {
        for (int k = 0; k < 4; ++k) out[i * out_stride + k] = in[k * in_stride + i];
    }
#endif
}

// Orders the non-temporal stores before all later stores.
inline void store_fence() {
#if defined(__SSE2__)
    _mm_sfence();
#endif
}

}  // namespace perspective
