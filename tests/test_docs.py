"""The repository's comments, docstrings and documents point only inside the repository: no
absolute paths of a development machine, no files beside the checkout, no issue numbers of a
tracker that does not ship with it, and the design document only as docs/DESIGN.md."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SKIP_DIRS = {".git", ".venv", ".pytest_cache", ".cache", "out", "build", "dist", "__pycache__"}
TEXT_SUFFIXES = {".py", ".md", ".yaml", ".yml", ".toml", ".txt", ".cfg", ".ini", ".sh", ".sdf",
                 ".urdf", ".xml", ".json", ".mtl"}
TEXT_NAMES = {"Makefile", "run", ".importlinter", ".gitignore"}

# Spelled in pieces so that this file does not match itself.
FORBIDDEN = {
    "an absolute path under the development machine's work folder": re.compile("/wo" + "rk/"),
    "a file beside the checkout": re.compile(r"\.\./sha" + "red"),
    "an issue number": re.compile(r"\biss" + r"ues? #?\d+", re.IGNORECASE),
    # docs/DESIGN.md, or a Markdown link target inside docs/ such as ](DESIGN.md#frames)
    "a design document outside docs/": re.compile(r"(?<!docs/)(?<!\]\()\bDES" + r"IGN\.md"),
}


def text_files():
    for path in sorted(ROOT.rglob("*")):
        rel = path.relative_to(ROOT)
        if any(part in SKIP_DIRS or part.endswith(".egg-info") for part in rel.parts[:-1]):
            continue
        if path.is_file() and (path.suffix in TEXT_SUFFIXES or path.name in TEXT_NAMES):
            yield path


def test_the_scan_sees_the_repository():
    files = {p.relative_to(ROOT).as_posix() for p in text_files()}
    for expected in ("README.md", "docs/DESIGN.md", "vioquad_drake/cli.py", "tests/test_docs.py",
                     "diagrams/sim_landing.yaml"):
        assert expected in files


def test_the_patterns_catch_what_they_name():
    samples = {
        "an absolute path under the development machine's work folder": "see /wo" "rk/x/y.txt",
        "a file beside the checkout": "in ../sha" "red/spec.txt",
        "an issue number": "(iss" "ue 8)",
        "a design document outside docs/": "as DES" "IGN.md says",
    }
    for what, text in samples.items():
        assert FORBIDDEN[what].search(text), what
    allowed = "docs/DES" "IGN.md, [the design](DES" "IGN.md#frames), an issue with the link"
    assert not any(p.search(allowed) for p in FORBIDDEN.values())


def test_no_reference_points_outside_the_repository():
    found = []
    for path in text_files():
        try:
            lines = path.read_text(encoding="utf-8").splitlines()
        except UnicodeDecodeError:
            continue
        for number, line in enumerate(lines, 1):
            for what, pattern in FORBIDDEN.items():
                if pattern.search(line):
                    found.append(f"{path.relative_to(ROOT)}:{number}: {what}: {line.strip()}")
    assert not found, "references outside the repository:\n" + "\n".join(found)
