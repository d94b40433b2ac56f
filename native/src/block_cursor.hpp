// The block cursor: a column evaluates its schedule block_steps entries at a time, and holds only the
// entries of the current block (and the two before it). While the column is quiet (nothing it reads
// can fill a row), a stretch of blocks whose terrain is hidden below the lowest useful row
// (StretchTest, bounds.hpp) is skipped but for its last entry, which stands in for the stretch: a
// stretch of n blocks is tried first, doubled after a hidden one and quartered after one that is not.
#pragma once

#include <algorithm>
#include <cstddef>
#include <limits>
#include <vector>

#include "bounds.hpp"
#include "sampler.hpp"
#include "schedule.hpp"

namespace perspective::internal {

constexpr int block_steps = 16;      // samples a column evaluates at a time
constexpr int max_skip_blocks = 64;  // blocks a hidden stretch skips at once, at most

class BlockCursor {
public:
    BlockCursor(const DistanceSchedule& schedule, const Options& options, Sampler& sampler, const StretchTest& stretch)
        : schedule_(schedule), reach_(options.reach), sampler_(sampler), stretch_(stretch) {
        block_.resize(block_steps + 2);
        if (schedule.table.empty()) own_steps_.resize(block_steps);
    }

    // Starts a column: nothing held, the schedule from its first entry.
    void start_column() {
        first_ = 0;
        count_ = 0;
        generated_to_ = -1.0;
        skip_blocks_ = 1;
    }

    // Schedule entry `index`, which must be held.
    TerrainSample& sample(long index) { return block_[static_cast<std::size_t>(index - first_)]; }

    // One past the last entry held.
    long held_end() const { return first_ + count_; }

    // Makes schedule entry `index` (one past those held) available, keeping the two before it, and
    // returns `index`. When `lowest_useful_row` is finite, the block of entries from `index` on is
    // skipped if no terrain over it can project above that row (as no entry of it could then fill or
    // refine anything): only its last entry is evaluated, and its index returned. Where the exact test
    // finds only the block's first entries hidden, all of them but the last are skipped in the same
    // way. `fills_below` is the sampler's (half a row over the horizon).
    [[gnu::always_inline]] long advance_to(long index, double fills_below,
                    double lowest_useful_row = std::numeric_limits<double>::infinity()) {
        if (index < first_ + count_) return index;
        const ScheduleStep* steps = nullptr;
        int new_entries = 0;
        if (!schedule_.table.empty()) {
            const std::size_t start = static_cast<std::size_t>(index);
            new_entries = static_cast<int>(std::min<std::size_t>(block_steps, schedule_.table.size() - start));
            steps = schedule_.table.data() + start;
        } else {
            // No table (a schedule too long to keep): generate the next block from the last distance.
            while (new_entries < block_steps && !(generated_to_ >= reach_)) {
                generated_to_ = generated_to_ < 0.0 ? schedule_.first() : schedule_.after(generated_to_);
                own_steps_[new_entries++] = schedule_.step(generated_to_);
            }
            steps = own_steps_.data();
        }
        if (new_entries > 1 && count_ > 0 && lowest_useful_row < std::numeric_limits<double>::infinity()) {
            const ScheduleStep before =
                schedule_.table.empty() ? schedule_.step(sample(index - 1).distance) : schedule_.table[index - 1];
            // With the table, a run of skip_blocks_ blocks is tried first (as near the observer, where
            // the path stays in one cell for many blocks). A hidden run doubles it, and so does a hidden
            // block once it is back at one; a run that is not hidden quarters it, and a block that is
            // not resets it.
            int skip = new_entries;
            if (!schedule_.table.empty() && skip_blocks_ > 1) {
                const long longest = static_cast<long>(schedule_.table.size()) - index;
                const int run = static_cast<int>(std::min<long>(static_cast<long>(skip_blocks_) * block_steps, longest));
                if (run > new_entries && stretch_.test(before, schedule_.table[index + run - 1], lowest_useful_row).hidden) {
                    skip = run;
                } else {
                    skip_blocks_ = std::max(1, skip_blocks_ / 4);
                }
            }
            Stretch block;
            block.hidden_up_to = -std::numeric_limits<double>::infinity();
            if (skip <= new_entries) block = stretch_.test(before, steps[new_entries - 1], lowest_useful_row);
            const double hidden_up_to = block.hidden_up_to;
            if (skip > new_entries || block.hidden) {
                if (skip > new_entries || skip_blocks_ == 1) skip_blocks_ = std::min(2 * skip_blocks_, max_skip_blocks);
                const ScheduleStep* const last =
                    skip > new_entries ? schedule_.table.data() + index + skip - 1 : steps + new_entries - 1;
                return hold_only(index + skip - 1, last, 1, fills_below);
            }
            skip_blocks_ = 1;
            // The entries up to `hidden_up_to` are hidden too: the block is evaluated from the last of
            // them on, which stands in for those before it, as a skipped block's last entry does.
            int hidden_entries = 0;
            while (hidden_entries < new_entries && steps[hidden_entries].distance <= hidden_up_to) ++hidden_entries;
            if (hidden_entries > 1) {
                const int from = hidden_entries - 1;
                return hold_only(index + from, steps + from, new_entries - from, fills_below);
            }
        }
        const int keep = std::min(count_, 2);
        std::copy(block_.begin() + (count_ - keep), block_.begin() + count_, block_.begin());
        first_ += count_ - keep;
        count_ = keep;
        sampler_.evaluate_block(steps, new_entries, block_.data() + count_, fills_below);
        count_ += new_entries;
        return index;
    }

private:
    // Makes schedule entries index .. index + count - 1, evaluated from their steps `from` on, the only
    // ones held (as a skip leaves them: those before are dropped), and returns `index`.
    long hold_only(long index, const ScheduleStep* from, int count, double fills_below) {
        sampler_.evaluate_block(from, count, block_.data(), fills_below);
        first_ = index;
        count_ = count;
        return index;
    }

    const DistanceSchedule& schedule_;
    double reach_;
    Sampler& sampler_;
    const StretchTest& stretch_;
    std::vector<TerrainSample> block_;     // evaluated schedule entries first_ .. first_ + count_ - 1
    std::vector<ScheduleStep> own_steps_;  // the block's steps, when the schedule has no table
    long first_ = 0;
    int count_ = 0;
    int skip_blocks_ = 1;         // blocks the next hidden test tries to skip at once
    double generated_to_ = -1.0;  // distance of the last step generated without a table; < 0 before the first
};

}  // namespace perspective::internal
