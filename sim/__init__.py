"""The simulated rig: wire-level device emulators coupled to one physical model. Emulators never import
the drivers (an emulator that reuses the driver's parsing cannot catch its bugs)."""
