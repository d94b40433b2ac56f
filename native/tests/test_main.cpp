// Runs every test registered with TEST() in the files linked with it, prints each
// failing test with its failed checks, and ends with "N passed, N failed".
// Exit status 0 when none failed.
#include "check.hpp"

int main() {
    int passed = 0, failed = 0;
    for (const check::Test& test : check::registry()) {
        check::failures() = 0;
        test.body();
        if (check::failures() == 0) {
            ++passed;
            std::printf("ok      %s\n", test.name);
        } else {
            ++failed;
            std::printf("FAILED  %s (%d check(s))\n", test.name, check::failures());
        }
    }
    std::printf("%d passed, %d failed\n", passed, failed);
    return failed == 0 ? 0 : 1;
}
