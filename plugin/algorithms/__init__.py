"""Processing algorithms of Perspective Relief, one a module."""
