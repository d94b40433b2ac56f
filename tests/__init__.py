"""Tests of the Perspective Relief plugin; a package so that test modules in different folders may share a name."""
