// Frame-camera geometry of a horizontal shot.
//
// The observer frame is local and metric: x east, y north (true north), z up,
// with the eye at the origin. Heights passed in are already relative to the eye
// and corrected for the curvature of the earth (see earth_drop below).
#pragma once

#include <cmath>

namespace perspective {

// How the film is laid out around the eye.
enum class Projection {
    Planar,       // a flat film at the focal length: the paper's camera; tan(theta) = x / f
    Cylindrical,  // the film unrolled on a cylinder of radius f (a panorama): theta = x / f, up to 360 degrees
};

// A camera of known geometry, shooting horizontally. As in the method paper
// ("shootings are always regarded as horizontal"), the principal point is the
// image centre and every image column is one vertical plane, one azimuth.
struct Camera {
    double focal_length_mm = 34.0;  // principal distance f, millimetres
    double film_width_mm = 36.0;    // film (sensor) width, millimetres
    int image_width = 1200;         // columns
    int image_height = 800;         // rows; pixels are square, film_width_mm / image_width on a side
    double azimuth = 0.0;           // optical axis, radians clockwise from true north
    Projection projection = Projection::Planar;  // flat film, or a cylinder around the eye

    // Pixel side on the film, millimetres.
    double pixel_mm() const { return film_width_mm / image_width; }

    // Film x (mm, right of the principal point) of the centre of column `column`.
    double column_film_x(int column) const {
        return (column + 0.5 - 0.5 * image_width) * pixel_mm();
    }

    // Angle theta of column `column` off the optical axis, radians, positive to the right:
    // tan(theta) = x / f for the column centre x on a planar film, theta = x / f on a cylinder.
    double column_angle(int column) const {
        const double x = column_film_x(column);
        return projection == Projection::Planar ? std::atan(x / focal_length_mm) : x / focal_length_mm;
    }

    // Image rows per unit of tan(elevation) in column `column`: a point at map distance d and
    // height dz above the eye lies at row H/2 - row_scale * dz / d. On a planar film the depth
    // along the axis is u = d cos(theta), so row_scale = f / (p cos theta); on a cylinder the
    // film is at f from the eye in every direction, so row_scale = f / p.
    double row_scale(int column) const {
        if (projection == Projection::Cylindrical) return focal_length_mm / pixel_mm();
        return focal_length_mm / (pixel_mm() * std::cos(column_angle(column)));
    }

    // Film distance from the eye to column `column`'s vertical line, in pixels: the sky's
    // elevation there is atan(y / that distance). sqrt(f^2 + x^2) / p on a planar film, f / p on a cylinder.
    double column_reach(int column) const {
        if (projection == Projection::Cylindrical) return focal_length_mm / pixel_mm();
        return std::hypot(focal_length_mm, column_film_x(column)) / pixel_mm();
    }
};

// Collinearity equations for a horizontal camera (omega = phi = 0, kappa = azimuth),
// after Kraus, Photogrammetry vol. 1, eq. 2.1-3, with the axis rotated into the map:
//   u = dx sin(a) + dy cos(a)        depth along the optical axis
//   v = dx cos(a) - dy sin(a)        offset to the right
//   x = f v / u,  y = f dz / u       film coordinates, mm, y up
// On a cylindrical film (a panorama) the column is the angle off the axis and
// the row the tangent of the elevation, both at the focal length:
//   x = f atan2(v, u),  y = f dz / hypot(dx, dy)
// and image coordinates (continuous, pixel centres at +0.5, row 0 at the top):
//   col = W/2 + x / p,  row = H/2 - y / p.
struct ImagePoint {
    double col = 0.0;   // continuous column
    double row = 0.0;   // continuous row
    double depth = 0.0; // u, metres along the optical axis; <= 0 means behind the camera
};

// The collinearity equations of one camera, its axis' sine and cosine taken once.
class Projector {
public:
    explicit Projector(const Camera& camera)
        : camera_(camera), s_(std::sin(camera.azimuth)), c_(std::cos(camera.azimuth)),
          p_(camera.pixel_mm()), f_(camera.focal_length_mm) {}

    // Image point of the ground point (dx, dy) metres east and north of the eye, dz above it.
    ImagePoint operator()(double dx, double dy, double dz) const {
        const double u = dx * s_ + dy * c_;
        const double v = dx * c_ - dy * s_;
        ImagePoint point;
        point.depth = u;
        if (camera_.projection == Projection::Cylindrical) {
            point.col = 0.5 * camera_.image_width + f_ * std::atan2(v, u) / p_;
            point.row = 0.5 * camera_.image_height - f_ * dz / std::hypot(dx, dy) / p_;
            return point;
        }
        point.col = 0.5 * camera_.image_width + f_ * v / u / p_;
        point.row = 0.5 * camera_.image_height - f_ * dz / u / p_;
        return point;
    }

private:
    const Camera& camera_;
    double s_, c_, p_, f_;
};

inline ImagePoint project(const Camera& camera, double dx, double dy, double dz) {
    return Projector(camera)(dx, dy, dz);
}

// Apparent drop of the ground below the eye's tangent plane at map distance d, metres:
//   drop = c d^2,  c = (1 - k) / (2 R)
// with k the coefficient of refraction and R the earth's radius (the usual
// levelling correction for curvature and refraction, e.g. GDAL's viewshed).
// earth_drop_factor is c, which the renderer keeps once a render.
constexpr double earth_drop_factor(double refraction, double earth_radius) {
    return (1.0 - refraction) / (2.0 * earth_radius);
}

constexpr double earth_drop(double distance, double refraction, double earth_radius) {
    return earth_drop_factor(refraction, earth_radius) * distance * distance;
}

}  // namespace perspective
