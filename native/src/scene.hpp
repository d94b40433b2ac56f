// What the workers of one render share, read-only while they run: the inputs, the levels of detail,
// the schedule, the eye height, and where each level's grid ends.
#pragma once

#include <cmath>

#include "perspective/render.hpp"
#include "schedule.hpp"

namespace perspective::internal {

struct HillshadeModel;

struct Scene {
    const Pyramid* dem = nullptr;          // mean levels of the DEM
    const Pyramid* shade = nullptr;        // mean levels of the hillshade, or null when no view is wanted
    // Where the levels are read apart and the hillshade is computed: one model a level of `dem`, each
    // computing the hillshade of that level's grid at the nodes a read takes (shade_source.hpp); null
    // where `shade` is given or no view is wanted.
    const HillshadeModel* shade_models = nullptr;
    const Pyramid* max_heights = nullptr;  // max levels of the DEM, or null with neither early exit nor crest refinement
    // Where the levels are read apart: the max levels of each level's own grid, whose level 0 is that
    // grid (dem->level(k), at its origin), bounding only the bilinear reads of level k inside it; all
    // null where max_heights is set, or with neither early exit nor crest refinement.
    const Pyramid* level_max[max_levels] = {};
    const FrameMap* map = nullptr;
    const Camera* camera = nullptr;
    const Options* options = nullptr;
    const Outputs* outputs = nullptr;
    const DistanceSchedule* schedule = nullptr;
    double eye = 0.0;                 // eye height, metres
    double nodata_top = NAN;          // the height nodata may hide (Options::nodata_top, else the highest known) when the DEM has nodata; NaN when it has none
    int frame_cols = 0;               // level-0 extent of the frame the levels lie in: columns and rows
    int frame_rows = 0;
};

// Where the DEM's levels end: a bilinear read at level k below (inner_col[k], inner_row[k]) needs no
// edge handling, and a sample beyond level-0 coordinates (last_col, last_row), or before -2, is off the DEM.
struct LevelExtent {
    double inner_col[max_levels] = {};
    double inner_row[max_levels] = {};
    double last_col = 0.0;
    double last_row = 0.0;

    explicit LevelExtent(const Scene& scene) {
        last_col = scene.frame_cols + 1.0;
        last_row = scene.frame_rows + 1.0;
        for (int k = 0; k < scene.dem->levels(); ++k) {
            inner_col[k] = scene.dem->level(k).cols - 1.0;
            inner_row[k] = scene.dem->level(k).rows - 1.0;
        }
    }
};

}  // namespace perspective::internal
