"""The docs say what the code does: the reference pages are what ``docs/generate.py`` makes
from the code, key by key, so a default changed in the code and not in the docs fails here."""

from __future__ import annotations

import pytest

from .conftest import docs_script

GENERATE = docs_script("generate")


@pytest.mark.parametrize("page", sorted(GENERATE.PAGES))
def test_the_reference_page_is_what_the_code_makes(page):
    written = (GENERATE.REFERENCE / page).read_text(encoding="utf-8")
    assert written == "\n".join(GENERATE.PAGES[page]()).rstrip() + "\n", (
        f"docs/reference/{page} is stale: run `python docs/generate.py`")


def test_every_key_of_every_table_is_documented():
    from testbed.config.fields import table_fields
    from testbed.config.keys import FAULT_KEYS, SCENARIO_TABLES, WORLD_TABLES

    kinds = [kind for _, kind in (*SCENARIO_TABLES, *WORLD_TABLES)] + list(FAULT_KEYS.values())
    kinds += list(GENERATE._components())
    undocumented = [f"{kind.__name__}.{spec.name}" for kind in kinds
                    for spec, _ in table_fields(kind)
                    if not spec.metadata.get("doc")]
    assert not undocumented


def test_a_changed_default_makes_the_page_stale(monkeypatch):
    from testbed.config import keys

    page = "\n".join(GENERATE.scenario_page())
    field = keys.RatesKeys.__dataclass_fields__["control_hz"]
    monkeypatch.setattr(field, "default", 25)
    assert "\n".join(GENERATE.scenario_page()) != page
