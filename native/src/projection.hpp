// The projection of one image column: a point at map distance d and height z projects to
//   row = H/2 - s tan(e),  tan(e) = (z - eye - c d^2) / d,
// the collinearity equations' row (camera.hpp, project) along the column's azimuth, with
// s = Camera::row_scale(column) rows per unit of tan(e) and c d^2 the curvature drop
// (earth_drop). The sampler computes the row in that order from the step's 1 / d; the bounds
// and the skyline's tangent go through row() and tangent().
#pragma once

namespace perspective::internal {

struct ColumnProjection {
    double half_height = 0.0;  // H / 2, rows
    double scale = 1.0;        // s: rows per unit of tan(elevation) in this column
    double eye = 0.0;          // eye height, metres
    double drop_factor = 0.0;  // c = (1 - k) / 2R, or 0 without curvature

    // The row of a point seen at tangent of elevation t.
    double row(double t) const { return half_height - scale * t; }
    // The tangent of elevation of row r.
    double tangent(double r) const { return (half_height - r) / scale; }
};

}  // namespace perspective::internal
