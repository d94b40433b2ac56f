// A sink for progress reports. Returning false asks the computation to stop.
#pragma once

namespace perspective {

class Progress {
public:
    virtual ~Progress() = default;
    // Called with the fraction done, 0 to 1, from the thread that started the
    // computation only, a few times a second. Return false to cancel.
    virtual bool report(double fraction) = 0;
};

// A sink that never cancels.
class NoProgress final : public Progress {
public:
    bool report(double) override { return true; }
};

}  // namespace perspective
