// Frame-camera geometry of a horizontal shot.
//
// The observer frame is local and metric: x east, y north (true north), z up,
// with the eye at the origin. Heights passed in are already relative to the eye
// and corrected for the curvature of the earth (see earth_drop below).
#pragma once

#include <cmath>

namespace perspective {

// A camera of known geometry, shooting horizontally. As in the method paper
// ("shootings are always regarded as horizontal"), the principal point is the
// image centre and every image column is one vertical plane, one azimuth.
struct Camera {
    double focal_length_mm = 34.0;  // principal distance f, millimetres
    double film_width_mm = 36.0;    // film (sensor) width, millimetres
    int image_width = 1200;         // columns
    int image_height = 800;         // rows; pixels are square, film_width_mm / image_width on a side
    double azimuth = 0.0;           // optical axis, radians clockwise from true north

    // Pixel side on the film, millimetres.
    double pixel_mm() const { return film_width_mm / image_width; }

    // Film x (mm, right of the principal point) of the centre of column `column`.
    double column_film_x(int column) const {
        return (column + 0.5 - 0.5 * image_width) * pixel_mm();
    }

    // Angle theta of column `column` off the optical axis, radians, positive to the right:
    // tan(theta) = x / f for the column centre x on a planar film.
    double column_angle(int column) const {
        return std::atan(column_film_x(column) / focal_length_mm);
    }
};

// Collinearity equations for a horizontal camera (omega = phi = 0, kappa = azimuth),
// after Kraus, Photogrammetry vol. 1, eq. 2.1-3, with the axis rotated into the map:
//   u = dx sin(a) + dy cos(a)        depth along the optical axis
//   v = dx cos(a) - dy sin(a)        offset to the right
//   x = f v / u,  y = f dz / u       film coordinates, mm, y up
// and image coordinates (continuous, pixel centres at +0.5, row 0 at the top):
//   col = W/2 + x / p,  row = H/2 - y / p.
struct ImagePoint {
    double col = 0.0;   // continuous column
    double row = 0.0;   // continuous row
    double depth = 0.0; // u, metres along the optical axis; <= 0 means behind the camera
};

inline ImagePoint project(const Camera& camera, double dx, double dy, double dz) {
    const double s = std::sin(camera.azimuth);
    const double c = std::cos(camera.azimuth);
    const double u = dx * s + dy * c;
    const double v = dx * c - dy * s;
    const double p = camera.pixel_mm();
    const double f = camera.focal_length_mm;
    ImagePoint point;
    point.depth = u;
    point.col = 0.5 * camera.image_width + f * v / u / p;
    point.row = 0.5 * camera.image_height - f * dz / u / p;
    return point;
}

// Apparent drop of the ground below the eye's tangent plane at map distance d, metres:
//   drop = (1 - k) d^2 / (2 R)
// with k the coefficient of refraction and R the earth's radius (the usual
// levelling correction for curvature and refraction, e.g. GDAL's viewshed).
inline double earth_drop(double distance, double refraction, double earth_radius) {
    return (1.0 - refraction) * distance * distance / (2.0 * earth_radius);
}

}  // namespace perspective
