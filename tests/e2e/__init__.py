"""End-to-end tests: the built plugin run through qgis_process."""
