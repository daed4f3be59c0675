"""Instrument drivers. They speak to a transport (serial port, VISA resource, Modbus client, vendor SDK)
and know nothing of the simulator, the sequencer or the reconstruction."""
