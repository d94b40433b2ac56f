// One worker's renderer: the pieces of a column's render, each owning its part of the state — the
// knot path (column_path.hpp), the bounds (bounds.hpp), the block cursor (block_cursor.hpp), the
// sampler (sampler.hpp), the crest location (crest.hpp) and the fill (fill.hpp) — put together by the
// march (march.cpp) over a task's columns, which it writes out as a tile (tiles.hpp).
#pragma once

#include <atomic>
#include <cmath>
#include <functional>
#include <limits>
#include <vector>

#include "block_cursor.hpp"
#include "bounds.hpp"
#include "cell_walk.hpp"
#include "column_path.hpp"
#include "crest.hpp"
#include "fill.hpp"
#include "projection.hpp"
#include "sampler.hpp"
#include "scene.hpp"
#include "tiles.hpp"

namespace perspective::internal {

class ColumnRenderer {
public:
    explicit ColumnRenderer(const Scene& scene);
    ColumnRenderer(const ColumnRenderer&) = delete;
    ColumnRenderer& operator=(const ColumnRenderer&) = delete;

    // Renders `columns` into the tile, then writes the tile into the outputs.
    // Calls `after_column` (if any) after each column; stops between columns
    // once `stop` is set, leaving the outputs unwritten.
    void run(const std::vector<int>& columns, const std::atomic<bool>& stop,
             const std::function<void()>& after_column = {});

    // Terrain samples read, all columns so far.
    double samples() const { return sampler_.samples(); }

private:
    void render_column(int column, int tile_column);
    void march();
    void note_bounded_end(const TerrainSample& last);
    std::uint8_t end_kind(const TerrainSample& beyond) const;

    // The column is finished once next.exit_row reaches this: never without early exit; always once
    // the column is full (exit_row is -inf without skips, the segment's bound with them, and +inf off the DEM).
    double exit_threshold() const {
        if (!options_.early_exit) return NAN;
        return fill_.skyline <= 0.0 ? -std::numeric_limits<double>::infinity() : fill_.skyline;
    }

    // True once nothing beyond `next` can show in this column: the column is full to the top of the
    // image, the march has left the DEM, or no terrain ahead, curved down, could rise above the skyline.
    bool nothing_beyond(const TerrainSample& next) const { return next.exit_row >= exit_threshold(); }

    const Scene& scene_;
    const Camera& camera_;
    const Options& options_;
    const DistanceSchedule& schedule_;
    const LevelExtent extent_;
    ColumnProjection projection_;
    ColumnPath path_;
    const MaxHeightBound heights_;
    const SegmentBound segments_;
    GroupBound group_;
    ColumnBound bound_;
    const CellWalk walk_;
    const StretchTest stretch_;
    Sampler sampler_;
    BlockCursor cursor_;
    CrestLocator crest_;
    Tile tile_;
    ColumnFill fill_;
    double quiet_margin_ = 0.0;  // samples more than this many rows below the skyline need no fill
    bool skips_ = false;         // hidden stretches of a column are skipped (early exit, with max levels)
};

}  // namespace perspective::internal
