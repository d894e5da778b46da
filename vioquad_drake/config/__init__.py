"""Config: the scenario, every choice of a run, as dataclasses read with Drake's
`yaml_load_typed` (`scenario.Scenario`, `load_scenario`, `dump_scenario`, `scenario_from_text`),
the loader that checks keys, types and ranges and names the key in its one-line `ScenarioError`
(`loader`), and the generator of docs/SCENARIO_REFERENCE.md from the fields' docs (`reference`).
Each component's constructor takes its own section of the scenario, never the whole tree.
"""
