"""The documentation stands alone and names code that exists.

- no file of the repository points outside it (``../shared``, ``/work``);
- every relative link of the Markdown documents resolves to a file of the
  repository, and every ``#anchor`` to a heading of that file;
- every function, class or constant that docs/method.md names after a module
  (``apm_cli/physics.py``, ``lift_coefficient``) is defined in that module.
"""

from __future__ import annotations

import ast
import functools
import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCS = ["README.md", "docs/method.md", "docs/data.md", "docs/results.md", "docs/scenarios.md",
        "docs/ga.md", "datasets/README.md"]


def _tracked_text_files() -> list[Path]:
    try:
        out = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True,
                             check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    suffixes = {".py", ".md", ".yaml", ".yml", ".toml", ".txt", ".cfg", ""}
    return [ROOT / p for p in out.splitlines()
            if Path(p).suffix in suffixes and (ROOT / p).is_file()]


def test_no_reference_outside_the_repository():
    outside = re.compile(r"\.\./shared|/work/shared|shared/paper")
    offenders = [f"{p.relative_to(ROOT)}:{i}" for p in _tracked_text_files()
                 if p.name != "test_docs.py"
                 for i, line in enumerate(p.read_text(errors="replace").splitlines(), 1)
                 if outside.search(line)]
    assert offenders == []


def _slug(heading: str) -> str:
    """GitHub's anchor of a Markdown heading."""
    text = re.sub(r"[^\w\- ]", "", heading.strip().lower())
    return text.replace(" ", "-")


def _anchors(path: Path) -> set[str]:
    text = re.sub(r"```.*?```", "", path.read_text(), flags=re.S)  # no headings in code
    return {_slug(m.group(1)) for m in re.finditer(r"^#+\s+(.*)$", text, flags=re.M)}


@pytest.mark.parametrize("doc", DOCS)
def test_relative_links_resolve(doc):
    path = ROOT / doc
    broken = []
    for link in re.findall(r"\]\(([^)\s]+)\)", path.read_text()):
        if re.match(r"[a-z]+:", link):
            continue  # http(s), mailto: outside the repository by intent
        target, _, anchor = link.partition("#")
        file = (path.parent / target).resolve() if target else path
        if not file.exists() or ROOT not in file.parents and file != ROOT:
            broken.append(link)
        elif anchor and (file.is_dir() or anchor not in _anchors(file)):
            broken.append(link)
    assert broken == []


def _module_file(name: str) -> Path:
    for candidate in (ROOT / name, ROOT / "apm_cli" / name):
        if candidate.is_file():
            return candidate
    found = [p for p in (ROOT / "apm_cli").rglob("*.py") if p.as_posix().endswith("/" + name)]
    assert len(found) == 1, f"docs/method.md names {name}: {len(found)} such modules"
    return found[0]


@functools.cache
def _definitions(module: Path) -> dict[str, set[str]]:
    """Top-level names of a module ('' key) and the attributes of each class."""
    tree = ast.parse(module.read_text())
    out: dict[str, set[str]] = {"": set()}

    def names(body) -> set[str]:
        found = set()
        for node in body:
            if isinstance(node, ast.FunctionDef | ast.ClassDef | ast.AsyncFunctionDef):
                found.add(node.name)
            elif isinstance(node, ast.Assign):
                found |= {t.id for t in node.targets if isinstance(t, ast.Name)}
            elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
                found.add(node.target.id)
        return found

    out[""] = names(tree.body)
    for node in tree.body:
        if isinstance(node, ast.ClassDef):
            out[node.name] = names(node.body)
    return out


def _named_code(text: str) -> list[tuple[str, str]]:
    """(module, name) pairs: each module path in backticks and the names after it.

    The names run on through ``,``, ``:``, ``;``, "and", "or" until other text;
    a name in parentheses is an aside (a key, a variable) and is not taken; a
    further module path in the run starts its own list.
    """
    token = r"`[\w./]+`"
    run = re.compile(rf"`((?:apm_cli/)?[\w/]+\.py)`((?:(?:[,:;]|\s+and|\s+or)?\s*(?:{token}"
                     r"|\([^)]*\)))+)")
    pairs = []
    for m in run.finditer(text):
        module = m.group(1)
        rest = re.sub(r"\([^)]*\)", "", m.group(2))
        for name in re.findall(r"`([\w./]+)`", rest):
            if name.endswith(".py"):
                module = name
            elif not name.startswith(("scipy.", "numpy.")):
                pairs.append((module, name))
    return pairs


def test_method_names_code_that_exists():
    pairs = _named_code((ROOT / "docs" / "method.md").read_text())
    assert len(pairs) > 50  # the page names most of the implementation
    missing = []
    for module, name in pairs:
        defs = _definitions(_module_file(module))
        owner, _, attr = name.rpartition(".")
        if not (attr in defs.get(owner, set()) if owner else name in defs[""]):
            missing.append(f"{module}: {name}")
    assert missing == []


def test_named_code_parser_reads_the_page_form():
    text = ("`apm_cli/physics.py`, `lift_coefficient` and `flight_path_angle_rad`; "
            "`models/altitude.py`, `PaperClimbAltitude` (its `altitude_ft`); "
            "`stages.py`, `fit_thrust`, `config.py`, `Case.uses`")
    assert _named_code(text) == [
        ("apm_cli/physics.py", "lift_coefficient"), ("apm_cli/physics.py", "flight_path_angle_rad"),
        ("models/altitude.py", "PaperClimbAltitude"), ("stages.py", "fit_thrust"),
        ("config.py", "Case.uses"),
    ]
