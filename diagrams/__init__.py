"""The packaged scenarios, installed as `vioquad_drake._data.diagrams`: `vioquad sim NAME` finds
`NAME.yaml` here when NAME is not a file (`vioquad_drake.core.paths.find_scenario`)."""
