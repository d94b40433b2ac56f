// A minimal test harness for the core's unit tests: TEST(name) { ... } registers a
// test, CHECK(condition) and CHECK_NEAR(actual, expected, tolerance) record a
// failure with its file and line and let the test go on. test_main.cpp runs every
// registered test and ends with the line "N passed, N failed".
#pragma once

#include <cmath>
#include <cstdio>
#include <functional>
#include <string>
#include <vector>

namespace check {

struct Test {
    const char* name;
    std::function<void()> body;
};

inline std::vector<Test>& registry() {
    static std::vector<Test> tests;
    return tests;
}

// Failures recorded by the test that is running.
inline int& failures() {
    static int count = 0;
    return count;
}

struct Register {
    Register(const char* name, std::function<void()> body) { registry().push_back({name, std::move(body)}); }
};

inline void fail(const char* file, int line, const std::string& what) {
    ++failures();
    std::printf("    %s:%d: %s\n", file, line, what.c_str());
}

// True when `actual` is within `tolerance` of `expected`; NaN matches NaN, infinities match exactly.
inline bool near(double actual, double expected, double tolerance) {
    if (std::isnan(expected)) return std::isnan(actual);
    if (std::isinf(expected)) return actual == expected;
    return std::fabs(actual - expected) <= tolerance;
}

}  // namespace check

#define CHECK_CONCAT_(a, b) a##b
#define CHECK_CONCAT(a, b) CHECK_CONCAT_(a, b)

#define TEST(name)                                                                      \
    static void name();                                                                 \
    static const check::Register CHECK_CONCAT(register_, name)(#name, name);            \
    static void name()

#define CHECK(condition)                                                                \
    do {                                                                                \
        if (!(condition)) check::fail(__FILE__, __LINE__, "CHECK(" #condition ") is false"); \
    } while (0)

#define CHECK_NEAR(actual, expected, tolerance)                                         \
    do {                                                                                \
        const double check_actual_ = (actual), check_expected_ = (expected);            \
        if (!check::near(check_actual_, check_expected_, (tolerance))) {                \
            char check_text_[256];                                                      \
            std::snprintf(check_text_, sizeof check_text_, "%s is %.17g, expected %.17g within %g", #actual, \
                          check_actual_, check_expected_, static_cast<double>(tolerance)); \
            check::fail(__FILE__, __LINE__, check_text_);                               \
        }                                                                               \
    } while (0)
