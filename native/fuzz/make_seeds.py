#!/usr/bin/python3
"""Write the fuzz seeds in native/fuzz/seeds/ (the input format is documented in fuzz_render.cpp).

    /usr/bin/python3 native/fuzz/make_seeds.py [folder]
    /usr/bin/python3 native/fuzz/make_seeds.py --regressions   # the hand-made regressions/

Each seed is one small scene, most of them valid, so that the fuzzer starts
from renders that reach the ray march, the fill and the early exit, and a few
that must be refused. The files are committed; rerun this after a change of
the input format.
"""
import math
import struct
import sys
from pathlib import Path

SPECIALS = ["nan", "inf", "-inf", "0", "-0", "1e300", "-1e300", "max", "lowest", "min", "denorm",
            "-denorm", "1e-300", "1", "-1", "0.5", "1e9", "-1e9", "2^31", "-2^31-1", "1e15", "1e-9",
            "3.5e38", "-3.5e38"]


class Seed:
    def __init__(self):
        self.data = bytearray()

    def u8(self, v):
        self.data.append(v & 0xFF)

    def u16(self, v):
        self.data += struct.pack("<H", v)

    def unit(self, t):
        self.u16(round(min(max(t, 0.0), 1.0) * 65535))

    def num(self, value, lo, hi, log=False):
        """``value`` as the nearest number of [lo, hi] the format can say, or a special by name."""
        if isinstance(value, str):
            self.special(value)
            return
        self.u8(0)
        self.unit(math.log(value / lo) / math.log(hi / lo) if log else (value - lo) / (hi - lo))

    def special(self, name):
        self.u8(224 + SPECIALS.index(name))


def scene(flags=0b00001111, rows=16, cols=16, cell=30.0, dem=None, dem_specials=(), shade_mode=0,
          nx=5, ny=5, step=120.0, map_mode=0, map_entries=None, width=48, height=32, azimuth=0.3,
          observer=1.5, reach=600.0, min_step=0.05, growth=1.0, max_step_cells=0.5, lod_pixels=1.0,
          breaks=(20.0, 1.3), outputs=0, progress=0, map_specials=(), focal=34.0, film=36.0,
          cell_size=None):
    s = Seed()
    s.u8(flags)
    s.u8(rows - 1)
    s.u8(cols - 1)
    s.num(cell, 0.5, 2000.0, log=True)
    if dem is None:  # a plane with a bump
        s.u8(1)
        s.num(200.0, -500.0, 5000.0)
        s.num(5.0, -200.0, 200.0)
        s.num(-3.0, -200.0, 200.0)
        s.num(300.0, 0.0, 2000.0)
    else:
        s.u8(0)
        for z in dem:
            s.num(z, -500.0, 5000.0)
    s.u8(len(dem_specials))
    for index, name in dem_specials:
        s.u8(index)
        s.special(name)
    s.u8(shade_mode)
    s.num(5.5, -7.0, 7.0)      # light azimuth, radians
    s.num(0.785, -1.6, 1.6)    # light altitude
    s.u8(0)                    # cell vectors from the cell side
    if shade_mode == 1:
        for k in range(rows * cols):
            s.num((37 * k) % 256, -50.0, 300.0)
    elif shade_mode == 2:
        s.num(128.0, 0.0, 255.0)
    s.u8(nx - 2)
    s.u8(ny - 2)
    s.num(step, 0.5, 5000.0, log=True)  # a special by name too
    s.u8(map_mode)
    if map_mode == 3:
        for c, r in map_entries:
            s.num(c, -20.0, 40.0)
            s.num(r, -20.0, 40.0)
    else:
        s.num((cols - 1) / 2, -1.0, cols)
        s.num((rows - 1) / 2, -1.0, rows)
        s.num(0.0, -3.2, 3.2)
        s.num(1.0, 0.5, 2.0)
        s.unit(0.5)
        s.unit(0.5)
    s.u8(len(map_specials))    # map entries overwritten: (2 k + 1 for row k, 2 k for col k, value)
    for which, value in map_specials:
        s.u8(which)
        s.num(value, -100.0, 100.0)
    s.num(focal, 1.0, 2000.0, log=True)
    s.num(film, 1.0, 200.0, log=True)
    s.u8(width - 1)
    s.u8(height - 1)
    s.num(azimuth, -7.0, 7.0)
    s.num(observer, -50.0, 3000.0)
    s.num(reach, 1.0, 2e5, log=True)
    s.num(0.13, -1.0, 1.5)
    s.u8(0)                    # the earth's radius
    s.num(min_step, 1e-3, 1e3, log=True)
    s.num(growth, 0.01, 100.0, log=True)
    s.num(max_step_cells, 0.01, 16.0, log=True)
    if cell_size is None:
        s.u8(0)                # cell_size = the cell side
    else:
        s.u8(1)
        s.num(cell_size, 0.5, 2000.0, log=True)
    s.num(lod_pixels, 0.05, 16.0, log=True)
    mode = flags >> 6
    if mode == 1:
        for b in breaks:
            s.num(b, 0.0, 1e5)
    elif mode == 3:
        s.num(breaks[0], 0.0, 1e5)
    else:
        s.num(breaks[0], 1.0, 1e4, log=True)
        s.num(breaks[1], 1.01, 4.0, log=True)
    s.u8(outputs)
    s.u8(progress)
    return bytes(s.data)


SEEDS = {
    "plain": scene(),
    "nodata": scene(flags=0b00111111, dem_specials=[(40, "nan"), (41, "nan"), (200, "nan"), (220, "inf")]),
    "per_cell": scene(flags=0b00001000, rows=6, cols=7, dem=[(k * 97) % 700 - 100.0 for k in range(42)],
                      shade_mode=1, width=20, height=20, azimuth=2.0),
    "free_map": scene(rows=4, cols=4, nx=3, ny=3, step=40.0, map_mode=3,
                      map_entries=[(0, 3), (1.5, 3), (3, 3), (0, 1.5), (1.5, 1.5), (3, 1.5), (0, 0), (1.5, 0), (3, 0)],
                      reach=100.0),
    "unsorted_breaks": scene(flags=0b01001111, breaks=[500.0, 100.0] + [1000.0 * k for k in range(1, 14)]),
    "one_cell": scene(rows=1, cols=1, width=3, height=5, reach=10.0),
    "cancelled": scene(progress=200),
    "some_outputs": scene(flags=0b00001011, outputs=0b11010110, shade_mode=4, width=64, height=64, growth=4.0),
}


# Hand-made inputs for the findings of the fuzzer, beside the fuzzer's own
# (minimised) inputs in regressions/; `make_seeds.py --regressions` writes them.
REGRESSIONS = {
    # a film width of DBL_MIN: the sky grades' row is -inf, cast to int (finish_column)
    "tiny_film_width": scene(rows=4, cols=4, width=1, height=4, film="min", observer=2000.0, reach=50.0),
    # a subnormal cell size: the longest step is 0, so the march never advances (a hang)
    "subnormal_cell_size": scene(rows=4, cols=4, width=1, height=4, cell_size="denorm", reach=50.0),
    # a subnormal lattice step: 1 / step is inf, cast to int as a knot index; reads far out of bounds (evaluate)
    "subnormal_map_step": scene(rows=4, cols=4, width=1, height=4, step="denorm", reach="denorm"),
    # a huge but finite frame map entry: cast to int in bound_heights
    "huge_map_entry": scene(rows=4, cols=4, cell=30.0, nx=4, ny=4, step=60.0, width=1, height=4, reach=50.0,
                            map_specials=[(28, "1e300")]),
}


def main():
    here = Path(__file__).resolve().parent
    if sys.argv[1:2] == ["--regressions"]:
        folder, inputs = here / "regressions", REGRESSIONS
    else:
        folder = Path(sys.argv[1]) if len(sys.argv) > 1 else here / "seeds"
        inputs = SEEDS
    folder.mkdir(parents=True, exist_ok=True)
    for name, data in inputs.items():
        (folder / name).write_bytes(data)
    print(f"{len(inputs)} inputs written to {folder}")


if __name__ == "__main__":
    main()
