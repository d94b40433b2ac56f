"""Scenes rendered once per test module: the ridge and the plain of tests/overlay/scene.py."""
import pytest

from tests.overlay import scene


@pytest.fixture(scope="session")
def ridge_render(tmp_path_factory):
    """(distance path, view path, DEM path) of the ridge seen from the observer, looking north, 100 mm lens."""
    folder = tmp_path_factory.mktemp("ridge_render")
    dem = scene.write(folder / "ridge.tif", scene.ridge_heights())
    distance, view = scene.render(dem, folder, "ridge")
    return distance, view, dem
