// Python bindings of the perspective core: argument checks, the GIL released
// while the core runs, and C++ errors mapped to Python exceptions.
// This is the only file of the project that includes pybind11.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <array>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "perspective/footprint.hpp"
#include "perspective/ground.hpp"
#include "perspective/render.hpp"

namespace py = pybind11;
using namespace pybind11::literals;

namespace {

constexpr double degrees = 3.14159265358979323846 / 180.0;

// A C-contiguous rows x cols output array whose data start on a 64-byte boundary (a cache line), so
// that the core can write its rows in whole lines past the caches. numpy allocates the storage (and
// advises huge pages for large arrays, as for any of its arrays); the array keeps it as its base.
template <typename T>
py::array_t<T> line_aligned(py::ssize_t rows, py::ssize_t cols) {
    constexpr std::size_t line = 64;
    py::array_t<std::uint8_t> storage(static_cast<py::ssize_t>(rows * cols * sizeof(T) + line));
    const auto address = reinterpret_cast<std::uintptr_t>(storage.mutable_data());
    T* const first = reinterpret_cast<T*>((address + line - 1) / line * line);
    return py::array_t<T>(std::vector<py::ssize_t>{rows, cols}, first, storage);
}

template <typename T>
py::array_t<T> checked(const py::handle& object, const char* name, bool allow_none = false) {
    if (allow_none && object.is_none()) return py::array_t<T>();
    if (!py::isinstance<py::array>(object)) {
        throw py::value_error(std::string(name) + " must be a numpy array");
    }
    auto array = py::reinterpret_borrow<py::array>(object);
    if (array.ndim() != 2) {
        throw py::value_error(std::string(name) + " must be 2-D; got " + std::to_string(array.ndim()) + " dimensions");
    }
    if (!array.dtype().is(py::dtype::of<T>())) {
        throw py::value_error(std::string(name) + " must have dtype " + std::string(py::str(py::dtype::of<T>())) +
                              "; got " + std::string(py::str(array.dtype())));
    }
    if (!(array.flags() & py::array::c_style)) {
        throw py::value_error(std::string(name) + " must be C-contiguous (use numpy.ascontiguousarray)");
    }
    return py::reinterpret_borrow<py::array_t<T>>(array);
}

perspective::Grid grid_of(const py::array_t<float>& array) {
    perspective::Grid grid;
    grid.data = array.data();
    grid.rows = static_cast<int>(array.shape(0));
    grid.cols = static_cast<int>(array.shape(1));
    return grid;
}

// Forwards progress to a Python callable, taking the GIL for the call only.
class CallbackProgress final : public perspective::Progress {
public:
    explicit CallbackProgress(py::object callback) : callback_(std::move(callback)) {}
    bool report(double fraction) override {
        if (callback_.is_none()) return true;
        py::gil_scoped_acquire gil;
        py::object answer = callback_(fraction);
        return answer.is_none() || py::bool_(answer);
    }

private:
    py::object callback_;
};

perspective::Schedule schedule_of(const std::string& name) {
    if (name == "exponential") return perspective::Schedule::Exponential;
    if (name == "uniform") return perspective::Schedule::Uniform;
    throw py::value_error("schedule must be 'exponential' or 'uniform'; got '" + name + "'");
}

perspective::Projection projection_of(const std::string& name) {
    if (name == "planar") return perspective::Projection::Planar;
    if (name == "cylindrical") return perspective::Projection::Cylindrical;
    throw py::value_error("projection must be 'planar' or 'cylindrical'; got '" + name + "'");
}

// The camera of the bindings' arguments: millimetres, pixels, and the azimuth in degrees.
perspective::Camera camera_of(double focal_length, double film_width, int image_width, int image_height,
                              double azimuth, const std::string& projection) {
    perspective::Camera camera;
    camera.focal_length_mm = focal_length;
    camera.film_width_mm = film_width;
    camera.image_width = image_width;
    camera.image_height = image_height;
    camera.azimuth = azimuth * degrees;
    camera.projection = projection_of(projection);
    return camera;
}

perspective::FrameMap frame_map_of(const py::array_t<double>& map_col, const py::array_t<double>& map_row,
                                   std::pair<double, double> map_origin, double map_step) {
    if (map_col.shape(0) != map_row.shape(0) || map_col.shape(1) != map_row.shape(1)) {
        throw py::value_error("map_col and map_row must have the same shape");
    }
    perspective::FrameMap map;
    map.col = map_col.data();
    map.row = map_row.data();
    map.ny = static_cast<int>(map_col.shape(0));
    map.nx = static_cast<int>(map_col.shape(1));
    map.x0 = map_origin.first;
    map.y0 = map_origin.second;
    map.step = map_step;
    return map;
}

perspective::ColumnOrder column_order_of(const std::string& name) {
    if (name == "adjacent") return perspective::ColumnOrder::Adjacent;
    if (name == "interleaved") return perspective::ColumnOrder::Interleaved;
    throw py::value_error("column_order must be 'adjacent' or 'interleaved'; got '" + name + "'");
}

py::dict render(const py::object& dem_object, const py::object& shade_object, const py::object& map_col_object,
                const py::object& map_row_object, std::pair<double, double> map_origin, double map_step,
                double focal_length, double film_width, int image_width, int image_height, double azimuth,
                const std::string& projection, double observer_height, double max_distance, bool curvature, double refraction,
                double earth_radius, const std::string& schedule, double growth_pixels, double min_growth, double min_step,
                double max_step_cells, double cell_size, bool lod, double lod_pixels, bool refine_peaks,
                bool early_exit, const std::string& column_order, int threads,
                const std::vector<double>& breaks, bool want_view, bool want_distance, bool want_classes,
                bool want_profile, py::object progress, const py::object& origins_object,
                const py::object& frame_shape_object) {
    // Levels read apart: dem (and shade) a list of arrays, level 0 first, with their origins.
    const bool levels = py::isinstance<py::list>(dem_object) || py::isinstance<py::tuple>(dem_object);
    std::vector<py::array_t<float>> dem_levels, shade_levels;
    std::vector<int> origin_cols, origin_rows;
    int frame_rows = 0, frame_cols = 0;
    if (levels) {
        for (const py::handle item : dem_object) dem_levels.push_back(checked<float>(item, "dem"));
        if (dem_levels.empty()) throw py::value_error("dem must hold at least one level");
        if (want_view) {
            if (shade_object.is_none()) throw py::value_error("shade must hold a level for each level of dem");
            for (const py::handle item : shade_object) shade_levels.push_back(checked<float>(item, "shade"));
            if (shade_levels.size() != dem_levels.size()) throw py::value_error("shade must hold a level for each level of dem");
        }
        const auto pairs = origins_object.cast<std::vector<std::pair<int, int>>>();
        if (pairs.size() != dem_levels.size()) throw py::value_error("origins must hold a (col, row) for each level of dem");
        for (const auto& pair : pairs) {
            origin_cols.push_back(pair.first);
            origin_rows.push_back(pair.second);
        }
        const auto shape = frame_shape_object.cast<std::pair<int, int>>();
        frame_rows = shape.first;
        frame_cols = shape.second;
    }
    const auto dem = levels ? dem_levels[0] : checked<float>(dem_object, "dem");
    const auto shade = levels ? (want_view ? shade_levels[0] : py::array_t<float>())
                              : checked<float>(shade_object, "shade", !want_view);
    const auto map_col = checked<double>(map_col_object, "map_col");
    const auto map_row = checked<double>(map_row_object, "map_row");
    const perspective::FrameMap map = frame_map_of(map_col, map_row, map_origin, map_step);
    for (std::size_t k = 0; k < shade_levels.size(); ++k) {
        if (shade_levels[k].shape(0) != dem_levels[k].shape(0) || shade_levels[k].shape(1) != dem_levels[k].shape(1)) {
            throw py::value_error("shade must have the shape of dem, level by level");
        }
    }
    if (!levels && want_view && (shade.shape(0) != dem.shape(0) || shade.shape(1) != dem.shape(1))) {
        throw py::value_error("shade must have the shape of dem");
    }
    if (breaks.size() != perspective::distance_classes - 1) {
        throw py::value_error("breaks must hold 15 distances; got " + std::to_string(breaks.size()));
    }
    if (image_width < 1 || image_height < 1) {
        throw py::value_error("image_width and image_height must be at least 1");
    }

    const perspective::Camera camera = camera_of(focal_length, film_width, image_width, image_height, azimuth, projection);

    perspective::Options options;
    options.observer_height = observer_height;
    options.max_distance = max_distance;
    options.curvature = curvature;
    options.refraction = refraction;
    options.earth_radius = earth_radius;
    options.schedule = schedule_of(schedule);
    options.growth_pixels = growth_pixels;
    options.min_growth = min_growth;
    options.min_step = min_step;
    options.max_step_cells = max_step_cells;
    options.cell_size = cell_size;
    options.level_of_detail = lod;
    options.lod_pixels = lod_pixels;
    options.column_order = column_order_of(column_order);
    options.refine_peaks = refine_peaks;
    options.early_exit = early_exit;
    options.threads = threads;
    std::copy(breaks.begin(), breaks.end(), options.breaks.begin());

    py::array_t<std::uint8_t> view = want_view ? line_aligned<std::uint8_t>(image_height, image_width) : py::array_t<std::uint8_t>();
    py::array_t<float> distance = want_distance ? line_aligned<float>(image_height, image_width) : py::array_t<float>();
    py::array_t<std::uint8_t> classes = want_classes ? line_aligned<std::uint8_t>(image_height, image_width) : py::array_t<std::uint8_t>();
    py::array_t<std::uint8_t> mask = want_view ? line_aligned<std::uint8_t>(image_height, image_width) : py::array_t<std::uint8_t>();
    py::array_t<double> skyline(image_width);
    py::array_t<double> skyline_distance(image_width);
    py::array_t<double> skyline_tangent(image_width);

    perspective::Outputs outputs;
    outputs.view = want_view ? view.mutable_data() : nullptr;
    outputs.distance = want_distance ? distance.mutable_data() : nullptr;
    outputs.classes = want_classes ? classes.mutable_data() : nullptr;
    outputs.mask = want_view ? mask.mutable_data() : nullptr;
    outputs.skyline = skyline.mutable_data();
    outputs.skyline_distance = skyline_distance.mutable_data();
    outputs.skyline_tangent = skyline_tangent.mutable_data();
    perspective::SkylineProfile profile;
    if (want_profile) outputs.profile = &profile;

    const perspective::Grid dem_grid = grid_of(dem);
    const perspective::Grid shade_grid = want_view ? grid_of(shade) : perspective::Grid{};
    CallbackProgress sink(std::move(progress));
    perspective::Summary summary;
    if (levels) {
        std::vector<perspective::Grid> dem_grids, shade_grids;
        for (const auto& level : dem_levels) dem_grids.push_back(grid_of(level));
        for (const auto& level : shade_levels) shade_grids.push_back(grid_of(level));
        const perspective::Pyramid dem_pyramid(dem_grids, origin_cols, origin_rows);
        const perspective::Pyramid shade_pyramid(shade_grids, origin_cols, origin_rows);
        py::gil_scoped_release release;
        summary = perspective::render_levels(dem_pyramid, want_view ? &shade_pyramid : nullptr, frame_cols, frame_rows,
                                             map, camera, options, outputs, sink);
    } else {
        py::gil_scoped_release release;
        summary = perspective::render(dem_grid, shade_grid, map, camera, options, outputs, sink);
    }
    py::object none = py::none();
    py::object profile_out = none;
    if (want_profile) {
        // Concatenated: column k's entries are [offsets[k], offsets[k + 1]).
        py::array_t<std::int64_t> offsets(image_width + 1);
        std::size_t total = 0;
        for (int k = 0; k < image_width; ++k) {
            offsets.mutable_at(k) = static_cast<std::int64_t>(total);
            total += profile.distance[k].size();
        }
        offsets.mutable_at(image_width) = static_cast<std::int64_t>(total);
        py::array_t<double> distances(static_cast<py::ssize_t>(total)), tangents(static_cast<py::ssize_t>(total));
        double* dp = distances.mutable_data();
        double* tp = tangents.mutable_data();
        for (int k = 0; k < image_width; ++k) {
            dp = std::copy(profile.distance[k].begin(), profile.distance[k].end(), dp);
            tp = std::copy(profile.tangent[k].begin(), profile.tangent[k].end(), tp);
        }
        profile_out = py::dict("offsets"_a = offsets, "distance"_a = distances, "tangent"_a = tangents);
    }
    return py::dict("profile"_a = profile_out, "view"_a = want_view ? py::object(view) : none,
                    "distance"_a = want_distance ? py::object(distance) : none,
                    "classes"_a = want_classes ? py::object(classes) : none,
                    "mask"_a = want_view ? py::object(mask) : none, "skyline"_a = skyline,
                    "skyline_distance"_a = skyline_distance, "skyline_tangent"_a = skyline_tangent,
                    "ground_height"_a = summary.ground_height, "samples"_a = summary.samples,
                    "levels"_a = summary.levels);
}

py::array_t<double> ground(const py::object& distance_object, const py::object& azimuths_object,
                           const py::object& dem_object, const py::object& map_col_object,
                           const py::object& map_row_object, std::pair<double, double> map_origin, double map_step,
                           const std::array<double, 6>& transform) {
    const auto distance = checked<float>(distance_object, "distance");
    const auto dem = checked<float>(dem_object, "dem");
    const auto map_col = checked<double>(map_col_object, "map_col");
    const auto map_row = checked<double>(map_row_object, "map_row");
    const perspective::FrameMap map = frame_map_of(map_col, map_row, map_origin, map_step);
    if (map.nx < 2 || map.ny < 2 || !(map_step > 0.0)) throw py::value_error("the frame map needs 2 x 2 points and a positive step");
    if (dem.size() == 0) throw py::value_error("dem must have at least one cell");
    const auto azimuths = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(azimuths_object);
    const py::ssize_t rows = distance.shape(0), cols = distance.shape(1);
    if (!azimuths || azimuths.ndim() != 1 || azimuths.shape(0) != cols) {
        throw py::value_error("azimuths must hold one angle (degrees) per column of distance");
    }
    std::vector<double> sin_az(cols), cos_az(cols);
    for (py::ssize_t k = 0; k < cols; ++k) {
        sin_az[k] = std::sin(azimuths.at(k) * degrees);
        cos_az[k] = std::cos(azimuths.at(k) * degrees);
    }
    py::array_t<double> out(std::vector<py::ssize_t>{3, rows, cols});
    double* x = out.mutable_data();
    const std::size_t plane = static_cast<std::size_t>(rows) * cols;
    const perspective::Grid grid = grid_of(dem);
    const float* d = distance.data();
    {
        py::gil_scoped_release release;
        perspective::ground_points(d, static_cast<int>(rows), static_cast<int>(cols), sin_az.data(), cos_az.data(),
                                   map, grid, transform, x, x + plane, x + 2 * plane);
    }
    return out;
}

template <typename T>
py::array_t<T, py::array::c_style | py::array::forcecast> vector_of(const py::object& object, const char* name) {
    auto array = py::array_t<T, py::array::c_style | py::array::forcecast>::ensure(object);
    if (!array || array.ndim() != 1) throw py::value_error(std::string(name) + " must be a 1-D array");
    return array;
}

py::array_t<std::uint8_t> footprint(const py::object& heights_object, const py::object& lattice_x_object,
                                    const py::object& lattice_y_object, const py::object& lattice_rows_object,
                                    const py::object& lattice_cols_object, const py::object& offsets_object,
                                    const py::object& profile_distance_object, const py::object& profile_tangent_object,
                                    const py::object& classes_object, double focal_length, double film_width,
                                    int image_width, int image_height, double azimuth, const std::string& projection,
                                    double eye, double drop_factor, double reach, const std::vector<double>& breaks) {
    const auto heights = checked<float>(heights_object, "heights");
    const auto lattice_x = checked<double>(lattice_x_object, "lattice_x");
    const auto lattice_y = checked<double>(lattice_y_object, "lattice_y");
    const auto rows = vector_of<double>(lattice_rows_object, "lattice_rows");
    const auto cols = vector_of<double>(lattice_cols_object, "lattice_cols");
    const auto offsets = vector_of<std::int64_t>(offsets_object, "offsets");
    const auto distances = vector_of<double>(profile_distance_object, "profile_distance");
    const auto tangents = vector_of<double>(profile_tangent_object, "profile_tangent");
    const auto classes = checked<std::uint8_t>(classes_object, "classes");
    if (lattice_x.shape(0) != rows.shape(0) || lattice_x.shape(1) != cols.shape(0) ||
        lattice_y.shape(0) != rows.shape(0) || lattice_y.shape(1) != cols.shape(0) || rows.shape(0) < 1 ||
        cols.shape(0) < 1) {
        throw py::value_error("lattice_x and lattice_y must be len(lattice_rows) x len(lattice_cols)");
    }
    if (offsets.shape(0) != image_width + 1 || distances.shape(0) != tangents.shape(0) ||
        offsets.at(image_width) != distances.shape(0)) {
        throw py::value_error("the profile must hold image_width + 1 offsets into its distances and tangents");
    }
    if (classes.shape(0) != image_height || classes.shape(1) != image_width) {
        throw py::value_error("classes must be image_height x image_width");
    }
    if (breaks.size() != perspective::distance_classes - 1) throw py::value_error("breaks must hold 15 distances");
    const perspective::Camera camera = camera_of(focal_length, film_width, image_width, image_height, azimuth, projection);
    perspective::NodeLattice lattice;
    lattice.x = lattice_x.data();
    lattice.y = lattice_y.data();
    lattice.rows = rows.data();
    lattice.cols = cols.data();
    lattice.nrows = static_cast<int>(rows.shape(0));
    lattice.ncols = static_cast<int>(cols.shape(0));
    for (int k = 0; k < image_width; ++k) {
        if (offsets.at(k) < 0 || offsets.at(k + 1) < offsets.at(k)) {
            throw py::value_error("the profile's offsets must start at 0 or more and never decrease");
        }
    }
    const perspective::ProfileView profile =
        perspective::ProfileView::concatenated(offsets.data(), distances.data(), tangents.data(), image_width);
    perspective::FootprintOptions options;
    options.eye = eye;
    options.drop_factor = drop_factor;
    options.reach = reach;
    std::copy(breaks.begin(), breaks.end(), options.breaks.begin());
    const perspective::Grid grid = grid_of(heights);
    py::array_t<std::uint8_t> out(std::vector<py::ssize_t>{heights.shape(0), heights.shape(1)});
    std::uint8_t* target = out.mutable_data();
    const std::uint8_t* pixels = classes.data();
    {
        py::gil_scoped_release release;
        perspective::footprint(grid, lattice, camera, profile, pixels, perspective::gap_class, options, target);
    }
    return out;
}

py::array_t<float> hillshade(const py::object& dem_object, double light_azimuth, double light_altitude,
                             double dx_dcol, double dx_drow, double dy_dcol, double dy_drow) {
    const auto dem = checked<float>(dem_object, "dem");
    if (dem.size() == 0) throw py::value_error("dem must have at least one cell");
    perspective::HillshadeOptions options;
    options.light_azimuth = light_azimuth * degrees;
    options.light_altitude = light_altitude * degrees;
    options.dx_dcol = dx_dcol;
    options.dx_drow = dx_drow;
    options.dy_dcol = dy_dcol;
    options.dy_drow = dy_drow;
    py::array_t<float> out(std::vector<py::ssize_t>{dem.shape(0), dem.shape(1)});
    const perspective::Grid grid = grid_of(dem);
    float* target = out.mutable_data();
    {
        py::gil_scoped_release release;
        perspective::hillshade(grid, target, options);
    }
    return out;
}

}  // namespace

PYBIND11_MODULE(_core, m) {
    m.doc() = "The perspective relief renderer's C++ core.";
    py::register_exception<perspective::Cancelled>(m, "Cancelled", PyExc_RuntimeError);
    // InvalidArgument (a ValueError) carries the rejected option's name as `field` and the rest of
    // the message as `reason`, so that callers map it to their own parameter without parsing text.
    static py::exception<perspective::InvalidArgument> invalid_argument(m, "InvalidArgument", PyExc_ValueError);
    py::register_exception_translator([](std::exception_ptr thrown) {
        try {
            if (thrown) std::rethrow_exception(thrown);
        } catch (const perspective::InvalidArgument& error) {
            const std::string message = error.what();
            const std::string& field = error.field();
            py::object instance = py::handle(invalid_argument.ptr())(message);
            instance.attr("field") = py::str(field);
            instance.attr("reason") = py::str(field.empty() ? message : message.substr(field.size() + 2));
            PyErr_SetObject(invalid_argument.ptr(), instance.ptr());
        }
    });
    m.attr("DISTANCE_CLASSES") = perspective::distance_classes;
    m.attr("SHADE_CLASSES") = perspective::shade_classes;
    m.attr("GAP_CLASS") = perspective::gap_class;

    const perspective::Options d;  // the core's defaults, the only place they are set
    const perspective::Camera c;
    py::dict defaults("growth_pixels"_a = d.growth_pixels, "min_growth"_a = d.min_growth,
                      "min_step"_a = d.min_step, "max_step_cells"_a = d.max_step_cells, "lod_pixels"_a = d.lod_pixels);
    m.attr("SAMPLING_DEFAULTS") = defaults;

    m.def("render", &render, "dem"_a, "shade"_a, "map_col"_a, "map_row"_a, "map_origin"_a, "map_step"_a,
          py::kw_only(), "focal_length"_a = c.focal_length_mm, "film_width"_a = c.film_width_mm,
          "image_width"_a = c.image_width, "image_height"_a = c.image_height, "azimuth"_a = 0.0, "projection"_a = "planar",
          "observer_height"_a = d.observer_height, "max_distance"_a = d.max_distance,
          "curvature"_a = d.curvature, "refraction"_a = d.refraction, "earth_radius"_a = d.earth_radius,
          "schedule"_a = "exponential", "growth_pixels"_a = d.growth_pixels, "min_growth"_a = d.min_growth,
          "min_step"_a = d.min_step, "max_step_cells"_a = d.max_step_cells, "cell_size"_a = d.cell_size,
          "lod"_a = d.level_of_detail, "lod_pixels"_a = d.lod_pixels, "refine_peaks"_a = d.refine_peaks, "early_exit"_a = d.early_exit,
          "column_order"_a = "adjacent", "threads"_a = d.threads,
          "breaks"_a, "want_view"_a = true, "want_distance"_a = true, "want_classes"_a = true,
          "want_profile"_a = false,
          "progress"_a = py::none(), "origins"_a = py::none(), "frame_shape"_a = py::none(),
          R"doc(Render a perspective view of a DEM from an observer at the frame origin.

Parameters
----------
dem : numpy.ndarray
    Heights in metres, 2-D C-contiguous float32; NaN marks nodata. Node (i, j)
    is the centre of cell (i, j).
shade : numpy.ndarray or None
    Brightness 0-255 on the DEM's grid, float32. Needed when ``want_view``.
map_col, map_row : numpy.ndarray
    2-D float64 lattices over the observer frame (x east, y north, metres),
    giving the DEM (col, row) of each lattice point; row index grows with y.
map_origin : tuple of float
    Frame (x, y) of lattice point (0, 0), metres.
map_step : float
    Lattice spacing, metres.
focal_length, film_width : float
    Principal distance and film width, millimetres.
image_width, image_height : int
    Image size in pixels; pixels are square.
azimuth : float
    Optical axis, degrees clockwise from true north.
projection : {'planar', 'cylindrical'}
    A flat film (the paper's camera; column angle atan(x / f)) or a film
    unrolled on a cylinder of radius f (a panorama; column angle x / f, up to
    360 degrees across).
observer_height : float
    Eye above the ground, metres.
max_distance : float
    Reach of the view, metres.
curvature : bool
    Lower distant ground by (1 - refraction) d^2 / (2 earth_radius).
refraction, earth_radius : float
    Coefficient of refraction and the earth's radius in metres.
schedule : {'exponential', 'uniform'}
    Spacing of the samples along a column.
growth_pixels, min_growth, min_step, max_step_cells : float
    Exponential step = clamp(max(growth_pixels * pixel angle, min_growth) * d,
    min_step, max_step_cells * cell of the level read); the Uniform step is
    the latter.
cell_size : float
    DEM cell side in metres.
lod, lod_pixels : bool, float
    Read far samples from coarser mean levels of the DEM once a level's cell
    is at most ``lod_pixels`` pixel footprints (pixel angle * d) wide.
refine_peaks : bool
    Locate exposed crests between samples: exactly on the bilinear surface
    where the path between them crosses a few cells of known terrain, by
    golden-section search elsewhere.
early_exit : bool
    Stop a column once nothing farther can show in it, and skip the
    stretches of it where nothing can (both bounded by max levels of the DEM).
column_order : {'adjacent', 'interleaved'}
    Render runs of neighbouring columns together (cache-friendly), or spread.
threads : int
    Worker threads; 0 means one per core.
breaks : sequence of float
    15 increasing upper bounds of distance classes 0..14, metres.
want_view, want_distance, want_classes : bool
    Which images to compute.
want_profile : bool
    Also return each column's rising skyline (``profile``): every terrain
    sample that rose above all nearer terrain of its column, as its map
    distance and the tangent of its elevation from the eye.
progress : callable or None
    Called with the fraction done; a false return (not None) cancels.
origins, frame_shape : list of (int, int), (int, int)
    With levels read apart: ``dem`` (and ``shade``) is then a list of 2-D arrays,
    level 0 first, each covering the nodes of its full level from node
    ``origins[k]`` = (col, row) on, in a frame of ``frame_shape`` = (rows, cols)
    level-0 nodes that the frame map locates. There must be as many levels as
    ``levels_of_detail`` gives. The shortcuts that need the max levels (skips of
    hidden stretches, early exit, crest tests) work on level 0's reads only.

Returns
-------
dict
    ``view`` (uint8, 16 s + d; sky 0..15), ``distance`` (float32 metres, NaN
    sky), ``classes`` (uint8, 1..16, 0 sky), each None when not wanted;
    ``mask`` (uint8, with the view: 255 known, 0 where nodata hid the terrain;
    there the view is 0, the distance NaN and the class ``GAP_CLASS``);
    ``skyline`` (float64 per column, continuous row of the highest terrain,
    clamped to [0, image_height]); ``skyline_distance`` and ``skyline_tangent``
    (float64 per column: map distance, metres, and tangent of the elevation
    angle from the eye, unclamped, of that terrain; NaN where none shows);
    ``ground_height``; ``samples``; ``levels``
    (levels of detail built); ``profile`` (with ``want_profile``, else None):
    a dict of ``offsets`` (int64, image_width + 1; column k's entries are
    ``offsets[k]:offsets[k + 1]``), ``distance`` and ``tangent`` (float64).

Raises
------
ValueError
    For arrays of the wrong shape, dtype or layout, and invalid parameters.
Cancelled
    When ``progress`` asked to stop.
)doc");

    m.def("ground", &ground, "distance"_a, "azimuths"_a, "dem"_a, "map_col"_a, "map_row"_a, "map_origin"_a,
          "map_step"_a, "transform"_a,
          R"doc(The ground seen at each pixel: DEM-CRS X, Y and the DEM's bilinear Z.

Parameters
----------
distance : numpy.ndarray
    Map distance per pixel, metres, 2-D C-contiguous float32 (a render's
    ``distance``); NaN for sky and gaps.
azimuths : numpy.ndarray
    True azimuth of each column, degrees (one per column of ``distance``).
dem : numpy.ndarray
    The window of heights the render read, float32, NaN for nodata.
map_col, map_row, map_origin, map_step
    The render's frame map (see ``render``).
transform : sequence of 6 float
    DEM node (col, row) of the window to the DEM's CRS:
    X = t0 + col t1 + row t2, Y = t3 + col t4 + row t5.

Returns
-------
numpy.ndarray
    float64, shape (3, rows, cols): X, Y, Z; NaN where the distance is NaN.
)doc");

    m.def("footprint", &footprint, "heights"_a, "lattice_x"_a, "lattice_y"_a, "lattice_rows"_a, "lattice_cols"_a,
          "offsets"_a, "profile_distance"_a, "profile_tangent"_a, "classes"_a, py::kw_only(), "focal_length"_a,
          "film_width"_a, "image_width"_a, "image_height"_a, "azimuth"_a, "projection"_a = "planar", "eye"_a,
          "drop_factor"_a, "reach"_a, "breaks"_a,
          R"doc(The cells of a DEM window that a render shows (see footprint.hpp).

Parameters
----------
heights : numpy.ndarray
    The window's heights, 2-D C-contiguous float32, NaN for nodata.
lattice_x, lattice_y : numpy.ndarray
    Frame metres (east, north) of the nodes of a coarse lattice of the window, float64,
    len(lattice_rows) x len(lattice_cols); every node between is bilinear.
lattice_rows, lattice_cols : numpy.ndarray
    Window rows and columns of the lattice, increasing, float64.
offsets, profile_distance, profile_tangent : numpy.ndarray
    The render's ``profile`` (``want_profile``).
classes : numpy.ndarray
    The render's classes, uint8, image_height x image_width.
focal_length, film_width, image_width, image_height, azimuth, projection
    The camera, as in ``render``.
eye, drop_factor, reach : float
    Eye height (metres), (1 - k) / 2R (0 without curvature), and the reach marched.
breaks : sequence of float
    The 15 distance class bounds.

Returns
-------
numpy.ndarray
    uint8 of the heights' shape: 1..16 the distance class of a cell seen, 0 hidden (or behind
    a gap), 255 outside the field of view and the reach (or nodata).
)doc");

    m.def("levels_of_detail", [](double focal_length, double film_width, int image_width, double max_distance,
                                 double cell_size, bool lod, double lod_pixels) {
              perspective::Camera camera;
              camera.focal_length_mm = focal_length;
              camera.film_width_mm = film_width;
              camera.image_width = image_width;
              perspective::Options options;
              options.max_distance = max_distance;
              options.cell_size = cell_size;
              options.level_of_detail = lod;
              options.lod_pixels = lod_pixels;
              return perspective::levels_of_detail(options, camera);
          },
          py::kw_only(), "focal_length"_a, "film_width"_a, "image_width"_a, "max_distance"_a, "cell_size"_a,
          "lod"_a = d.level_of_detail, "lod_pixels"_a = d.lod_pixels,
          "The levels of detail a render reads: level k from cell_size 2^k / (lod_pixels pixel angle) metres on.");
    m.def("hillshade", &hillshade, "dem"_a, py::kw_only(), "light_azimuth"_a = 315.0, "light_altitude"_a = 45.0,
          "dx_dcol"_a = 30.0, "dx_drow"_a = 0.0, "dy_dcol"_a = 0.0, "dy_drow"_a = -30.0,
          R"doc(Hillshade a DEM by Horn's gradient and Lambert's law.

Parameters
----------
dem : numpy.ndarray
    Heights in metres, 2-D C-contiguous float32; NaN marks nodata.
light_azimuth, light_altitude : float
    Where the light comes from: degrees clockwise from true north, and
    degrees above the horizon.
dx_dcol, dx_drow, dy_dcol, dy_drow : float
    Frame metres (x east, y north) per DEM column and per DEM row.

Returns
-------
numpy.ndarray
    float32 brightness 0-255, NaN where the DEM is nodata.
)doc");
}
