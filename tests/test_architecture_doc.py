"""docs/architecture.md matches the code: every module it names exists, every module is named."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "architecture.md"


def named_modules() -> set[str]:
    return set(re.findall(r"`(humocap/[\w/]+\.py)`", DOC.read_text(encoding="utf-8")))


def actual_modules() -> set[str]:
    return {p.relative_to(ROOT).as_posix() for p in (ROOT / "humocap").rglob("*.py")}


def test_every_module_named_in_the_architecture_exists():
    missing = sorted(named_modules() - actual_modules())
    assert not missing, f"docs/architecture.md names modules that do not exist: {missing}"


def test_every_module_is_in_the_architecture():
    unnamed = sorted(actual_modules() - named_modules())
    assert not unnamed, f"modules missing from docs/architecture.md: {unnamed}"


def test_the_doc_names_a_good_part_of_the_package():
    assert len(named_modules()) >= 50            # the test above cannot pass on an empty doc
