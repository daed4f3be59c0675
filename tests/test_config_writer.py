"""TOML writing of rig configs (``ctc sim serve --write-rig``) round-trips through the loader."""

from __future__ import annotations

import tomllib

from foundation.config import load_rig_text
from foundation.config.writer import dump_toml


def test_default_rig_round_trips(sim_rig):
    data = sim_rig.model_dump(mode="json", exclude_none=True)
    text = dump_toml(data, header="live endpoints\nsecond line")
    assert text.startswith("# live endpoints\n# second line\n")
    assert load_rig_text(text) == sim_rig


def test_strings_and_nested_values_are_quoted_safely():
    data = {
        "name": 'a "quoted" \\ name',
        "t": {"x": [1.5, 2], "inline": {"a": "b"}, "deep": {"k": True}},
        "rows": [{"a": 1}, {"a": 2}],
        "none": None,
    }
    assert tomllib.loads(dump_toml(data)) == {k: v for k, v in data.items() if v is not None}
