"""Acquisition: rig procedures, interlocks, the per-view sequencer and forcing tuning. It drives
instruments through their interfaces and cannot tell a simulated rig from a real one."""
