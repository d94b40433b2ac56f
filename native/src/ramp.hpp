// The row values of one fill: distance, view value and class along a column's
// rows, where the line of sight of row r meets the segment between two samples
// at t(r) = max(min((near_row - r) per_row, 1), t_floor) from the near end.
//
// With SSE2 (every x86-64) eight rows are computed at a time, two doubles to a
// register, in the same operations and order as the plain loop, so that both
// give the same bits. Groups are aligned to the end of the rows, and the one
// nearest the top may start up to 7 rows above `begin`: the caller must allow
// that (the renderer fills front to back, so rows above a fill are always
// written again later, by a farther fill or the sky).
#pragma once

#include <algorithm>
#include <cstdint>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

namespace perspective {

// One fill's interpolation. Row r takes t(r) as above; per_row 0 with t_floor 1
// gives the far end's values throughout.
struct Ramp {
    double near_row = 0.0;       // the near end's row, less half a row (rows are sampled at their centres)
    double per_row = 0.0;        // 1 / (near end's row - far end's row), or 0
    double t_floor = 0.0;        // lowest t: 0, or 1 with per_row 0
    double near_distance = 0.0;  // distance at t = 0, metres
    double distance_span = 0.0;  // distance at t = 1, less that at t = 0
    double near_shade = 0.0;     // shade (0..255) at t = 0
    double shade_span = 0.0;     // shade at t = 1, less that at t = 0

    // As max(min(x, 1), t_floor) for a number x (the same bits as the SSE2 path), and t_floor for NaN
    // (an infinite near row with per_row 0), where the SSE2 path's min and max also give t_floor.
    double t(int r) const {
        const double x = (near_row - r) * per_row;
        return x > t_floor ? (x < 1.0 ? x : 1.0) : t_floor;
    }
    double distance(int r) const { return near_distance + t(r) * distance_span; }
};

// Shade classes 1..15 of brightness 0..255: 1 + floor(v 15 / 256), and 16 s + d the view value of shade
// class s and distance class d.
constexpr double shade_per_level = 15.0 / 256.0;
constexpr int top_shade_step = 14;  // the brightest class less 1

// Writes rows [begin, end) of the planes the flags name, all of distance class d: the distance,
// the view value 16 (1 + floor(v 15 / 256)) + d of shade v = near_shade + t shade_span, and the
// class byte d + 1. With SSE2 and end >= 8, rows [max(0, begin - 7), begin) may be written too.
// Always inlined into the fills: where GCC 12 chose not to (after an unrelated change to the march), renders
// took 6 to 15 % more instructions.
template <bool View, bool Distance, bool Classes>
[[gnu::always_inline]] inline void write_ramp(const Ramp& ramp, int begin, int end, int d, std::uint8_t* view,
                                              float* distances, std::uint8_t* classes) {
    if (begin >= end) return;
#if defined(__SSE2__)
    if (end >= 8 && end - begin > 1) {
        const __m128d near_row = _mm_set1_pd(ramp.near_row), per_row = _mm_set1_pd(ramp.per_row);
        const __m128d one = _mm_set1_pd(1.0), t_floor = _mm_set1_pd(ramp.t_floor);
        const __m128d near_distance = _mm_set1_pd(ramp.near_distance), distance_span = _mm_set1_pd(ramp.distance_span);
        const __m128d near_shade = _mm_set1_pd(ramp.near_shade), shade_span = _mm_set1_pd(ramp.shade_span);
        const __m128d per_level = _mm_set1_pd(shade_per_level), top_step = _mm_set1_pd(top_shade_step);
        const __m128d two = _mm_set1_pd(2.0);
        const __m128i view_base = _mm_set1_epi16(static_cast<short>(16 + d));
        const __m128i class_byte = _mm_set1_epi8(static_cast<char>(d + 1));
        for (int group = end - 8;; group -= 8) {
            const int r = std::max(group, 0);
            __m128d row = _mm_set_pd(r + 1.0, r);
            __m128i shade[4];
            for (int pair = 0; pair < 4; ++pair, row = _mm_add_pd(row, two)) {
                const __m128d t =
                    _mm_max_pd(_mm_min_pd(_mm_mul_pd(_mm_sub_pd(near_row, row), per_row), one), t_floor);
                if constexpr (Distance) {
                    const __m128d distance = _mm_add_pd(near_distance, _mm_mul_pd(t, distance_span));
                    _mm_storel_pi(reinterpret_cast<__m64*>(distances + r + 2 * pair), _mm_cvtpd_ps(distance));
                }
                if constexpr (View) {
                    const __m128d level = _mm_mul_pd(_mm_add_pd(near_shade, _mm_mul_pd(t, shade_span)), per_level);
                    shade[pair] = _mm_cvttpd_epi32(_mm_min_pd(level, top_step));
                }
            }
            if constexpr (View) {
                const __m128i low = _mm_unpacklo_epi64(shade[0], shade[1]), high = _mm_unpacklo_epi64(shade[2], shade[3]);
                const __m128i values = _mm_add_epi16(_mm_slli_epi16(_mm_packs_epi32(low, high), 4), view_base);
                _mm_storel_epi64(reinterpret_cast<__m128i*>(view + r), _mm_packus_epi16(values, values));
            }
            if constexpr (Classes) _mm_storel_epi64(reinterpret_cast<__m128i*>(classes + r), class_byte);
            if (r <= begin) return;
        }
    }
#endif
    for (int r = begin; r < end; ++r) {
        const double t = ramp.t(r);
        if constexpr (Distance) distances[r] = static_cast<float>(ramp.near_distance + t * ramp.distance_span);
        if constexpr (View) {
            const double level = (ramp.near_shade + t * ramp.shade_span) * shade_per_level;
            view[r] = static_cast<std::uint8_t>(16 * (1 + static_cast<int>(std::min(level, double{top_shade_step}))) + d);
        }
        if constexpr (Classes) classes[r] = static_cast<std::uint8_t>(d + 1);
    }
}

}  // namespace perspective
