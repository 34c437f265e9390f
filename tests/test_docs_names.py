"""Every module, object and file that README.md and the docs name exists: a module moved or a
file renamed fails here until the pages follow.

Checked: inline code spans that are dotted paths into a prefmpc package
(`prefmpc_mpc.stability.stabilizing_theta`: the longest importable module, then attributes) and
spans that are repository paths (`tests/test_graph.py`, `src/...`, `prefmpc_common/qos.py`).
"""

from __future__ import annotations

import importlib
import re
from pathlib import Path

import pytest

from doc_blocks import ROOT, doc_files, inline_spans

PACKAGES = ("prefmpc_common", "prefmpc_plant", "prefmpc_mpc", "prefmpc_learner",
            "prefmpc_human", "prefmpc_analysis", "prefmpc_bringup")  # fmt: skip
DOTTED = re.compile(rf"^({'|'.join(PACKAGES)})(\.[A-Za-z_]\w*)*$")
TOP_FOLDERS = ("src/", "tests/", "bench/", "docker/", "tools/", ".ci/", "docs/")
PATH = re.compile(r"^[\w./-]+/[\w.-]+$")


SPANS = [s for path in doc_files() for s in inline_spans(path)]
NAMES = sorted({(w, t) for w, t in SPANS if DOTTED.match(t)})


def resolves(dotted: str) -> bool:
    parts = dotted.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            target = importlib.import_module(".".join(parts[:cut]))
        except ImportError:
            continue
        for name in parts[cut:]:
            if not hasattr(target, name):
                return False
            target = getattr(target, name)
        return True
    return False


@pytest.mark.parametrize(("where", "name"), NAMES, ids=[f"{w}:{n}" for w, n in NAMES])
def test_each_named_module_or_object_exists(where: str, name: str) -> None:
    assert resolves(name), f"{where}: {name} is no module or object"


def repository_path(text: str) -> Path | None:
    """Where a path that the docs show lives: from the root, or inside a package's folder
    (`prefmpc_common/qos.py`, `prefmpc_human/test/test_web_access.py`); None: not ours."""
    if text.startswith("docs/_build"):
        return None  # the build's output
    if text.startswith(TOP_FOLDERS) or Path(text).parts[0] in ("README.md", "Makefile"):
        return ROOT / text
    package = Path(text).parts[0]
    if package in PACKAGES:
        inner = ROOT / "src" / package / text
        return inner if inner.exists() else ROOT / "src" / text
    return None


PATHS = sorted({(w, t) for w, t in SPANS if PATH.match(t) and repository_path(t) and "<" not in t})
"""The spans that are paths of this repository (not an output folder such as `OUT/bag/`)."""


@pytest.mark.parametrize(("where", "text"), PATHS, ids=[f"{w}:{t}" for w, t in PATHS])
def test_each_named_file_exists(where: str, text: str) -> None:
    path = repository_path(text)
    assert path is not None
    assert path.exists(), f"{where}: {text} does not exist"


def test_the_docs_name_modules_and_files() -> None:
    assert len(NAMES) > 20
    assert len(PATHS) > 10


def readme_links() -> list[str]:
    """The relative targets of README.md's Markdown links (the docs pages; Sphinx checks the
    pages' own cross-references)."""
    text = (ROOT / "README.md").read_text()
    return sorted({t for t in re.findall(r"\]\(([^)#\s]+)\)", text) if "://" not in t})


@pytest.mark.parametrize("target", readme_links())
def test_each_readme_link_exists(target: str) -> None:
    assert (ROOT / target).exists(), f"README.md links to {target}, which does not exist"
