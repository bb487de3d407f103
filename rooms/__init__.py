"""Bundled room files, named room sets and their seeded generator."""
