"""Where the project's files are: the repository root, models/ and diagrams/."""

from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[2]
MODELS_DIR = REPO_ROOT / "models"
DIAGRAMS_DIR = REPO_ROOT / "diagrams"
PACKAGE_XML = MODELS_DIR / "package.xml"
DEFAULT_SCENARIO = DIAGRAMS_DIR / "sim_landing.yaml"


def resolve(path) -> Path:
    """A path from a scenario: absolute, or relative to the repository root."""
    p = Path(path)
    return p if p.is_absolute() else REPO_ROOT / p


def add_project_packages(parser) -> None:
    """Make `package://vioquad_models/...` resolvable for a Drake Parser."""
    parser.package_map().AddPackageXml(str(PACKAGE_XML))
