"""Calibration diagnostics: repositioning, refraction, blur / depth of field, two-orientation
calibration. See docs/calibration-diagnostics.md."""
