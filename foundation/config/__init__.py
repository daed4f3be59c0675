"""Rig configuration: a TOML file validated against :class:`RigConfig`.

``load_rig(path)`` reads and validates a rig file; ``default_sim_rig()`` returns the embedded default
simulated rig (``foundation/data/sim_rig.toml``, the facts of ``docs/conventions.md``). Validation errors are
raised as :class:`foundation.errors.ConfigError` whose message names the key, the value and what is allowed.
"""

from foundation.config.loader import default_sim_rig, default_sim_rig_path, load_rig, load_rig_text
from foundation.config.rig import RigConfig

__all__ = ["RigConfig", "default_sim_rig", "default_sim_rig_path", "load_rig", "load_rig_text"]
