// Crest and terrain-edge location between samples. A sampled crest (a sample higher in the image than
// both neighbours) stands for the true one somewhere between its neighbours at distances a < b: where
// the path between them crosses a few whole cells of known terrain it is located exactly, at the
// greatest tangent of the elevation q(u) / (da + u) over each stretch of cell_walk.hpp, found at the
// stretch's ends or where its derivative vanishes,
//   (da + u)^2 = da^2 + (f0 - f1 da) / f2;
// elsewhere by golden-section search (16 iterations: 0.618^16 = 5e-4 of the bracket). Where the
// terrain ends (the DEM's edge, nodata) between a sample with terrain and one without, the end is
// found by bisection.
#pragma once

#include "bounds.hpp"
#include "cell_walk.hpp"
#include "column_path.hpp"
#include "projection.hpp"
#include "sampler.hpp"
#include "scene.hpp"

namespace perspective::internal {

constexpr double refine_margin_rows = 2.0;  // crests this close below the skyline are refined too

class CrestLocator {
public:
    CrestLocator(const Scene& scene, const ColumnPath& path, const CellWalk& walk, const MaxHeightBound& heights,
                 const ColumnProjection& projection, Sampler& sampler)
        : schedule_(*scene.schedule), path_(path), walk_(walk), heights_(heights), projection_(projection),
          sampler_(sampler), refine_peaks_(scene.options->refine_peaks) {}

    // True when `current` is a sampled crest (higher than both neighbours) above `skyline`, or close
    // below it where the max levels allow the true crest between its neighbours to show above it: the
    // crest is then located. A crest that stays below the skyline fills nothing.
    bool is_candidate(const TerrainSample& previous, const TerrainSample& current, const TerrainSample& next,
                      double skyline) const {
        return current.row < skyline + refine_margin_rows && refine_peaks_ && previous.valid && next.valid &&
               current.row < previous.row && current.row <= next.row &&
               (current.row < skyline || may_show(previous, next, skyline));
    }

    // The highest point (smallest row) of the terrain between distances a and b: the crest that a
    // coarse step may straddle.
    TerrainSample locate(double a, double b);

    // The farthest terrain before `invalid` (a distance with none), from `valid` on, by bisection.
    TerrainSample terrain_end(const TerrainSample& valid, double invalid);

    // The distance `best` of the greatest tangent of elevation of the surface between map distances
    // a < b, walked exactly. False where the walk cannot decide, or a and b read different levels of detail.
    bool exact_crest(double a, double b, double& best) const;

private:
    // True unless the max levels show that no terrain between two samples (on the DEM) can rise
    // above `skyline`: a crest located there could then fill nothing.
    [[gnu::pure]] bool may_show(const TerrainSample& previous, const TerrainSample& next, double skyline) const;

    const DistanceSchedule& schedule_;
    const ColumnPath& path_;
    const CellWalk& walk_;
    const MaxHeightBound& heights_;
    const ColumnProjection& projection_;
    Sampler& sampler_;
    bool refine_peaks_;
};

}  // namespace perspective::internal
