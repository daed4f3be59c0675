"""The foundation: rig configuration schema, run-file format, campaign layout, clock, errors, units.

It imports no other package of the project."""
