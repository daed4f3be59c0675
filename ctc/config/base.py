"""The strict base model every configuration section derives from."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict


class Section(BaseModel):
    """A configuration table: unknown keys are refused (a typo never passes silently)."""

    model_config = ConfigDict(extra="forbid", validate_assignment=True, str_strip_whitespace=True)
