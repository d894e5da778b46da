"""The repository's models/, diagrams/ and tools/ as installed packages.

pyproject maps `vioquad_drake._data.models` to models/, `.diagrams` to diagrams/ and `.tools` to
tools/ (package-dir), so the folders stay at the top of the checkout and ship in the wheel;
`vioquad_drake.core.paths` finds them with importlib.resources. Nothing here is imported by
the library except through those paths (the tools are run, as `python -m
vioquad_drake._data.tools.fake_px4`, or imported by the tests).
"""
