"""The model, pad and world generators, the thrust-map fit and the PX4-semantics MAVLink peer,
installed as `vioquad_drake._data.tools`. Each runs as `python tools/NAME.py` in a checkout or
`python -m vioquad_drake._data.tools.NAME` anywhere, and imports as that package (the tests,
`vioquad fly --spawn-peer`)."""
