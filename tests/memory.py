"""Memory of the test process, for the load tests, and the mark for tests that limit it."""
import os

import pytest

# AddressSanitizer maps terabytes of shadow memory, so a child under a limit on the address space
# cannot start under it (``make test-sanitize`` preloads the runtime).
needs_address_space_limit = pytest.mark.skipif(
    "libasan" in os.environ.get("LD_PRELOAD", ""),
    reason="AddressSanitizer's shadow memory cannot run under a limit on the address space")


# AddressSanitizer's redzones and quarantine double a render's peak: a measured peak means nothing there.
measures_peak_memory = pytest.mark.skipif(
    "libasan" in os.environ.get("LD_PRELOAD", ""),
    reason="AddressSanitizer's redzones and quarantine inflate the peak memory measured")


def rss():
    """Resident set size of this process now, bytes (VmRSS in /proc/self/status)."""
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024
    raise RuntimeError("no VmRSS in /proc/self/status")
