"""Where the project's files are: the models, the scenarios and the tools.

models/, diagrams/ and tools/ stay at the top of the repository and are installed as the
packages `vioquad_drake._data.models`, `.diagrams` and `.tools` (pyproject's package-dir), so
`importlib.resources` finds them the same way in a checkout installed editable (the folders
themselves) and in an installed wheel (copies inside the package).

A file named in a scenario (`pad.layout`, a Kalibr camchain, a thrust map) is an absolute path
or a path relative to the current directory; `package://vioquad_models/...` names a file in
the packaged models (as Drake's Parser reads `vehicle.model`).

A scenario given on the command line is a path, or else the name of a packaged scenario
(`sim_landing`, `hover.yaml`): see `find_scenario`.
"""

from importlib.resources import files
from pathlib import Path

PACKAGE_URL = "package://vioquad_models/"     # models/package.xml names the package


def _data_dir(name: str) -> Path:
    try:
        folder = files(f"vioquad_drake._data.{name}")
    except ModuleNotFoundError as e:
        raise RuntimeError(f"vioquad_drake._data.{name} is not installed: install the package "
                           "(`pip install -e .` in a checkout) rather than putting it on "
                           "sys.path") from e
    return Path(str(folder))


MODELS_DIR = _data_dir("models")
DIAGRAMS_DIR = _data_dir("diagrams")
TOOLS_DIR = _data_dir("tools")
PACKAGE_XML = MODELS_DIR / "package.xml"
DEFAULT_SCENARIO = DIAGRAMS_DIR / "sim_landing.yaml"


class ScenarioNotFound(FileNotFoundError):
    """Neither a scenario file nor a packaged scenario's name (config turns it into a
    ScenarioError; core cannot import config)."""


def scenario_names() -> list[str]:
    """The packaged scenarios, by name."""
    return sorted(p.stem for p in DIAGRAMS_DIR.glob("*.yaml"))


def find_scenario(text) -> Path:
    """The scenario file `text` names: the path itself if that file exists (returned as given),
    else, for a bare name with no folder, the packaged scenario `diagrams/<name>[.yaml]`."""
    path = Path(text)
    if path.is_file():
        return path
    if len(path.parts) == 1:
        packaged = DIAGRAMS_DIR / (path.name if path.suffix == ".yaml" else path.name + ".yaml")
        if packaged.is_file():
            return packaged
    raise ScenarioNotFound(f"{text}: no such scenario file ({path.absolute()}) nor packaged "
                           f"scenario; the packaged ones: {', '.join(scenario_names())}")


def resolve(path) -> Path:
    """A file named in a scenario: `package://vioquad_models/...` in the packaged models, else
    the path itself (absolute, or relative to the current directory)."""
    text = str(path)
    if text.startswith(PACKAGE_URL):
        return MODELS_DIR / text[len(PACKAGE_URL):]
    return Path(text)


def add_project_packages(parser) -> None:
    """Make `package://vioquad_models/...` resolvable for a Drake Parser."""
    parser.package_map().AddPackageXml(str(PACKAGE_XML))
