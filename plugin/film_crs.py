"""The coordinate reference system of the images: film millimetres.

The images are georeferenced on the film, with the principal point at (0, 0),
x to the right and y up, in millimetres. That is no place on the earth, so
their CRS is an engineering (local) CRS: QGIS and GDAL then know it is valid
and not geographic, and that no transformation leads from it to a map CRS, so
the images are never reprojected onto a map and QGIS does not ask for a CRS.

Every layer drawn on the same film (a wireline, a label, an outline) takes the
CRS of the distance raster, which is this one with the same name.

No qgis, no GDAL: the WKT is plain text, read by GDAL, PROJ and QGIS alike.
"""
from __future__ import annotations

FILM_CRS_PREFIX = "Perspective Relief film"
FILM_DATUM = "Perspective Relief film plane: principal point at (0, 0), x right, y up"


def view_name(longitude: float, latitude: float, azimuth: float, focal_length: float | None = None,
              eye_height: float | None = None) -> str:
    """The name of a view's film CRS: 'Perspective Relief film, 35.33000 N 23.90000 E, az 120.00, 34 mm,
    eye 1.5 m'.

    The observer's geographic position (degrees, 5 decimals: about 1 m), the azimuth of the optical
    axis (degrees from true north), the focal length (mm) and the eye's height above the ground (m)
    tell views apart: film millimetres of one are other lines of sight in another.
    """
    north = "N" if latitude >= 0 else "S"
    east = "E" if longitude >= 0 else "W"
    name = f"{FILM_CRS_PREFIX}, {abs(latitude):.5f} {north} {abs(longitude):.5f} {east}, az {azimuth % 360.0:.2f}"
    if focal_length is not None:
        name += f", {focal_length:g} mm"
    if eye_height is not None:
        name += f", eye {eye_height:g} m"
    return name


def same_view(name: str, other: str) -> bool:
    """Whether two film CRS names may be one view's: equal, or one a name that names no lens and eye
    (which says nothing of them) and that the other begins with."""
    return name == other or name.startswith(other + ", ") or other.startswith(name + ", ")


def film_crs_wkt(name: str) -> str:
    """WKT2 of the engineering CRS of film millimetres called `name`: a Cartesian
    plane, x to the right and y up, both in millimetres."""
    quoted = str(name).replace('"', '""')  # WKT doubles a quote inside a quoted name
    return (f'ENGCRS["{quoted}",'
            f'EDATUM["{FILM_DATUM}"],'
            'CS[Cartesian,2],'
            'AXIS["film x, to the right (x)",east,ORDER[1],LENGTHUNIT["millimetre",0.001]],'
            'AXIS["film y, up (y)",north,ORDER[2],LENGTHUNIT["millimetre",0.001]]]')
