"""Two renders' SAMPLING metadata told apart (terrain_change.sampling_differences) and the warning that
says which to render again (sampling_warning)."""
from perspective_relief import terrain_change


def sampling(**options):
    return {"SAMPLING": ", ".join(f"{key}={value}" for key, value in sorted(options.items()))}


def test_numbers_are_compared_as_numbers_and_an_option_one_lacks_is_no_difference():
    a = sampling(growth_pixels="8", lod_pixels="1.0", schedule="exponential")
    b = sampling(growth_pixels="8.0", lod_pixels="1", schedule="exponential", lod_relief="True")
    assert terrain_change.sampling_differences(a, b) == []
    c = sampling(growth_pixels="4.0", lod_pixels="0.64", schedule="uniform")
    assert terrain_change.sampling_differences(a, c) == [("growth_pixels", "8", "4.0"), ("lod_pixels", "1.0", "0.64"),
                                                         ("schedule", "exponential", "uniform")]


def test_the_warning_redoes_the_coarser_render_with_the_finer_lod_pixels_and_names_the_other_options():
    differing = [("growth_pixels", "8", "4.0"), ("lod_pixels", "0.64", "1.0"), ("schedule", "exponential", "uniform")]
    text = terrain_change.sampling_warning(differing, "EXISTING", "PROPOSED")
    assert text.startswith("PROPOSED: was sampled otherwise than EXISTING (SAMPLING_GROWTH 4.0 instead of 8; "
                           "SAMPLING_LOD_PIXELS 1.0 instead of 0.64; sampling option schedule (the Python API's) "
                           "uniform instead of exponential)")
    assert ("render PROPOSED again with SAMPLING_LOD_PIXELS 0.64 and SAMPLING_LOD_RELIEF false, so that it reads the "
            "levels the other read") in text
    assert text.endswith("; and render both with the same SAMPLING_GROWTH, sampling option schedule (the Python "
                         "API's)")
    odd = terrain_change.sampling_warning([("lod_pixels", "1.0", "x")], "EXISTING", "PROPOSED")
    assert odd.endswith("render both with the same SAMPLING_LOD_PIXELS")


def test_the_relief_rule_differs_only_where_the_levels_read_differ_and_one_fix_mends_both():
    """lod_relief True against False at the same lod_pixels (a smooth DEM, not lowered): the same levels,
    no difference. Where the rule lowered one render, both differ, and the one fix (the other's
    lod_pixels with the rule off, which reads exactly those levels) mends both; where the rule-on render
    is the coarser one (at the floor, say), the same fix reads its levels with the rule off."""
    on, off = sampling(lod_pixels="1.0", lod_relief="True"), sampling(lod_pixels="1.0", lod_relief="False")
    assert terrain_change.sampling_differences(on, off) == []
    lowered = sampling(lod_pixels="0.62", lod_relief="True")
    differing = terrain_change.sampling_differences(lowered, off)
    assert differing == [("lod_pixels", "0.62", "1.0"), ("lod_relief", "True", "False")]
    text = terrain_change.sampling_warning(differing, "EXISTING", "PROPOSED")
    assert "SAMPLING_LOD_PIXELS 1.0 instead of 0.62; SAMPLING_LOD_RELIEF False instead of True" in text
    assert text.endswith("; render PROPOSED again with SAMPLING_LOD_PIXELS 0.62 and SAMPLING_LOD_RELIEF false, so "
                         "that it reads the levels the other read"), text
    finer_off = sampling(lod_pixels="0.5", lod_relief="False")
    text = terrain_change.sampling_warning(terrain_change.sampling_differences(on, finer_off), "EXISTING", "PROPOSED")
    assert text.endswith("; render EXISTING again with SAMPLING_LOD_PIXELS 0.5 and SAMPLING_LOD_RELIEF false, so "
                         "that it reads the levels the other read"), text
    older = {"SAMPLING": "lod_relief=True"}  # lod_pixels not recorded: the rule's difference stands
    text = terrain_change.sampling_warning(terrain_change.sampling_differences(older, off), "EXISTING", "PROPOSED")
    assert text.endswith("; render both with the same SAMPLING_LOD_RELIEF"), text


def test_a_render_with_a_footprint_against_one_without_is_told_to_read_alike():
    """A render with a footprint reads no levels of detail (lod False): against one that read levels (its
    lod_pixels lowered by the relief rule, say), the lod difference stands, and the fix is to render both
    with the footprint or both without, not to match lod_pixels, which the footprint's render does not use.
    Two renders with footprints differ in nothing levels of detail would read."""
    with_footprint = sampling(lod="False", lod_pixels="1.0", lod_relief="True")
    without = sampling(lod="True", lod_pixels="0.62", lod_relief="True")
    differing = terrain_change.sampling_differences(with_footprint, without)
    assert differing == [("lod", "False", "True"), ("lod_pixels", "1.0", "0.62")]
    text = terrain_change.sampling_warning(differing, "EXISTING", "PROPOSED")
    assert text.startswith("PROPOSED: was sampled otherwise than EXISTING (levels of detail on instead of off; "
                           "SAMPLING_LOD_PIXELS 0.62 instead of 1.0)"), text
    assert text.endswith("; render both with OUTPUT_FOOTPRINT, or both without it (a render with a footprint reads "
                         "the terrain at full resolution, without levels of detail, as the Python API's sampling lod "
                         "False does)"), text
    assert "SAMPLING_LOD_PIXELS 1" not in text.split("; render")[1]
    other = sampling(lod="False", lod_pixels="3.0", lod_relief="False")
    assert terrain_change.sampling_differences(with_footprint, other) == []


def test_levels_read_from_overviews_and_from_cells_are_told_apart():
    """DEM_READ's sources per level: a level from an overview (resampled or not) against one averaged from
    the cells is a warning that names the levels and says to build both DEMs' overviews alike, or
    neither; the same sources, a level only one of them read, or one window, are none."""
    def read(*sources):
        return {"DEM_READ": "; ".join(f"level {k} ({1 << k} x {1 << k} cells a node) from {1000 * k} m to "
                                      f"{1000 * (k + 1)} m: {source}" for k, source in enumerate(sources))}

    overviews = read("the DEM's cells", "resampled by area from the DEM's overview, whose cells are not 2^k DEM "
                     "cells", "the DEM's overview")
    cells = read("the DEM's cells", "averaged from the DEM's cells", "averaged from the DEM's cells")
    assert terrain_change.level_sources(overviews) == {0: "cells", 1: "overview", 2: "overview"}
    assert terrain_change.read_warning(overviews, cells, "EXISTING", "PROPOSED") == (
        "PROPOSED: read levels of detail 1, 2 from its DEM's cells, and EXISTING from its DEM's overviews, so far "
        "terrain may differ where nothing changed; give both DEMs overviews built alike from their cells as they "
        "are now (gdaladdo -r average), or neither")
    assert terrain_change.read_warning(overviews, overviews, "EXISTING", "PROPOSED") == ""
    assert terrain_change.read_warning(overviews, read("the DEM's cells", "the DEM's overview"), "E", "P") == ""
    window = {"DEM_READ": "one full-resolution window of 10 x 10 cells from column 0, row 0: the map outputs "
                          "(footprint) need it"}
    assert terrain_change.level_sources(window) == {}
    assert terrain_change.read_warning(overviews, window, "EXISTING", "PROPOSED") == ""
    off = read("the DEM's cells", "off the DEM, not read")
    assert terrain_change.level_sources(off) == {0: "cells"}
    # Level 1 the other way round from level 2: each is told with its own sources.
    mixed = read("the DEM's cells", "averaged from the DEM's cells", "the DEM's overview")
    assert terrain_change.read_warning(read("the DEM's cells", "the DEM's overview", "averaged from the DEM's cells"),
                                       mixed, "EXISTING", "PROPOSED").startswith(
        "PROPOSED: read level of detail 1 from its DEM's cells, and EXISTING from its DEM's overviews; and level of "
        "detail 2 from its DEM's overviews, and EXISTING from its DEM's cells, so far terrain may differ")
