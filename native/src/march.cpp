// The column march (method paper, section 3): each image column is one azimuth, walked front to
// back along the distance schedule. Each sample projects to a continuous row, and the rows between
// the column's horizon and the new sample are filled front to back (fill.hpp), so that no row is left
// empty between samples. Samples that lie well below the skyline, where nothing shows, only move the
// march on; a hidden stretch is skipped (block_cursor.hpp); an exposed crest, or the end of the
// terrain, is located between samples (crest.hpp); and the column stops once no terrain ahead can
// rise above its skyline (bounds.hpp).
#include "column_renderer.hpp"

#include <cmath>
#include <limits>

namespace perspective::internal {
namespace {
constexpr double infinity = std::numeric_limits<double>::infinity();
}  // namespace

ColumnRenderer::ColumnRenderer(const Scene& scene)
    : scene_(scene), camera_(*scene.camera), options_(*scene.options), schedule_(*scene.schedule), extent_(scene),
      heights_(scene), segments_(scene, heights_), group_(camera_, options_, schedule_, columns_per_task),
      walk_(scene, path_, extent_), stretch_(scene, path_, walk_, heights_, projection_),
      sampler_(scene, path_, projection_, bound_, extent_), cursor_(schedule_, options_, sampler_, stretch_),
      crest_(scene, path_, walk_, heights_, projection_, sampler_), tile_(*scene.outputs, camera_.image_height),
      fill_(scene, tile_, projection_) {
    projection_.half_height = 0.5 * camera_.image_height;
    projection_.eye = scene.eye;
    projection_.drop_factor = schedule_.drop_factor;
    quiet_margin_ = options_.refine_peaks ? refine_margin_rows : 0.0;
    skips_ = options_.early_exit && heights_.available();
    path_.resize(schedule_.knots);
    bound_.rows.assign(schedule_.segments, -infinity);  // set per column with skips (ColumnBound::set)
}

void ColumnRenderer::run(const std::vector<int>& columns, const std::atomic<bool>& stop,
                         const std::function<void()>& after_column) {
    tile_.columns = columns;
    const int n = static_cast<int>(columns.size());
    const int group = group_.columns();
    for (int k = 0; k < n; ++k) {
        if (stop.load(std::memory_order_relaxed)) return;
        if (skips_ && k % group == 0) {
            const int last = std::min(n, k + group) - 1;
            group_.bounded = last > k && columns[last] - columns[k] == last - k &&
                             group_.bound(columns[k], columns[last], *scene_.map, segments_);
        }
        render_column(columns[k], k);
        if (after_column) after_column();
    }
    write_tile(tile_, camera_, *scene_.outputs);
}

void ColumnRenderer::render_column(int column, int tile_column) {
    fill_.start(column, tile_column, camera_.column_reach(column));
    const double theta = camera_.column_angle(column);
    const double azimuth = camera_.azimuth + theta;
    projection_.scale = camera_.row_scale(column);
    sampler_.start_column();
    path_.place(*scene_.map, schedule_, std::sin(azimuth), std::cos(azimuth));
    if (skips_) bound_.set(group_, segments_, path_, projection_);
    march();
    fill_.finish(column, sampler_.gap_row);
}

// The sample before the current one is schedule entry `last` or, when `previous_off_schedule` is set,
// `off_schedule`: a crest or terrain end located between entries, or the last entry of a skipped
// stretch standing in for the one before it.
void ColumnRenderer::march() {
    const double reach = options_.reach;
    cursor_.start_column();
    cursor_.advance_to(0, fill_.horizon - 0.5);
    fill_.cover(cursor_.sample(0), cursor_.sample(0));
    if (cursor_.sample(0).distance >= reach) return;
    long n = 1;
    cursor_.advance_to(n, fill_.horizon - 0.5);
    long last = 0;
    bool previous_off_schedule = false;
    TerrainSample off_schedule;
    TerrainSample beyond_reach;  // the `next` of the last entry: no terrain
    const bool refine_peaks = options_.refine_peaks;
    while (true) {
        // Samples whose successor is held and that change nothing, in a loop of their own: the quiet
        // ones (below), and those at or below the skyline that are no crest to locate: cover could fill
        // no row for them, as the next row to fill, the one above the horizon, has its centre above the skyline.
        const double lowest_useful_row = fill_.skyline + quiet_margin_;
        const double exit_at = exit_threshold();
        const TerrainSample* const held = &cursor_.sample(cursor_.held_end() - 1);
        const TerrainSample* sample = &cursor_.sample(n);
        for (; sample < held; ++sample) {
            const TerrainSample& next = sample[1];
            const bool ends = refine_peaks && sample->valid && !next.valid;  // located in the loop below
            if (!(sample->row > lowest_useful_row) || ends) {
                if (ends || !(sample->row >= fill_.skyline) ||
                    crest_.is_candidate(previous_off_schedule ? off_schedule : cursor_.sample(last), *sample, next,
                                        fill_.skyline)) {
                    break;
                }
            }
            last = n++;
            previous_off_schedule = false;
            if (next.exit_row >= exit_at) {
                note_bounded_end(*sample);
                return;
            }
        }
        const bool more = cursor_.sample(n).distance < reach;
        if (more) {
            const bool quiet = skips_ && cursor_.sample(n).row > fill_.skyline + quiet_margin_;
            const long after = n + 1 < cursor_.held_end()
                                   ? n + 1
                                   : cursor_.advance_to(n + 1, fill_.horizon - 0.5,
                                                        quiet ? fill_.skyline + quiet_margin_ : infinity);
            if (after != n + 1) {
                // Skipped a hidden block: its last entry is current, and stands in for the one before it,
                // which lies in the block too, so that nothing is filled between them.
                n = after;
                off_schedule = cursor_.sample(n);
                previous_off_schedule = true;
                continue;
            }
        }
        TerrainSample& current = cursor_.sample(n);
        TerrainSample& next = more ? cursor_.sample(n + 1) : beyond_reach;
        const bool ends = refine_peaks && more && current.valid && !next.valid;
        if (current.row > fill_.skyline + quiet_margin_ && !ends) {
            // Hidden, and too far below the skyline to be a crest worth locating: cover would do nothing.
            last = n;
            previous_off_schedule = false;
            if (!more || nothing_beyond(next)) {
                if (more) note_bounded_end(current);
                break;
            }
            ++n;
            continue;
        }
        TerrainSample& previous = previous_off_schedule ? off_schedule : cursor_.sample(last);
        bool stepped = false;
        if (crest_.is_candidate(previous, current, next, fill_.skyline)) {
            TerrainSample crest = crest_.locate(previous.distance, next.distance);
            if (crest.row < current.row) {
                if (crest.distance < current.distance) {
                    fill_.cover(previous, crest);
                    fill_.cover(crest, current);
                } else {
                    fill_.cover(previous, current);
                    fill_.cover(current, crest);
                    off_schedule = crest;
                    previous_off_schedule = true;
                    stepped = true;
                }
            } else {
                fill_.cover(previous, current);
            }
        } else {
            fill_.cover(previous, current);
        }
        if (!stepped && ends) {
            // The terrain ends here (the DEM's edge, or nodata): find where, so that its silhouette does not
            // fall short by up to a step.
            TerrainSample edge = crest_.terrain_end(current, next.distance);
            fill_.cover(current, edge);
            fill_.note_end(edge, end_kind(next));
            off_schedule = edge;
            previous_off_schedule = true;
            stepped = true;
        } else if (more && !next.valid) {
            // The terrain ends within the step to next, not located (refine_peaks off), or past a crest
            // located in that last step, which then ends the terrain marched.
            fill_.note_end(stepped ? off_schedule : current, end_kind(next));
        }
        if (!more) fill_.note_end(current, skyline_at_reach);
        if (!stepped) {
            last = n;
            previous_off_schedule = false;
        }
        if (!more || nothing_beyond(next)) {
            if (more && next.valid) note_bounded_end(stepped ? off_schedule : current);
            break;
        }
        ++n;
    }
}

// How the terrain ended at `beyond`, a sample without terrain: nodata, or the DEM's edge (render.hpp).
std::uint8_t ColumnRenderer::end_kind(const TerrainSample& beyond) const {
    return sampler_.read_nodata(beyond) ? skyline_at_nodata : skyline_at_dem_edge;
}

// The march stops short of the reach where no terrain ahead can rise above the skyline. Where the
// line of sight leaves the terrain before the reach all the same (the DEM's edge, or nodata that
// could not rise above it), the skyline may be that terrain's end: found from `last`, terrain, and
// noted (ColumnFill::note_end), at the cost of a search only in such columns.
void ColumnRenderer::note_bounded_end(const TerrainSample& last) {
    if (!last.valid) return;
    // The search only looks: the nodata it meets must not widen the column's gaps (finish's gap_row).
    const double gap_row = sampler_.gap_row;
    const TerrainSample at_reach = sampler_.evaluate(options_.reach);
    if (!at_reach.valid) {
        const TerrainSample end = crest_.terrain_end(last, options_.reach);
        fill_.note_end(end, end_kind(at_reach));
    }
    sampler_.gap_row = gap_row;
}

}  // namespace perspective::internal
