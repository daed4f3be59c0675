"""Signal analysis used by acquisition and reconstruction: mode analysis, frame times, phase."""
