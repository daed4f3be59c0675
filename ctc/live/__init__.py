"""The operator's live view: a local web page served by the process that owns the rig's devices."""
