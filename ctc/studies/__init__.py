"""Studies that combine the simulator with the reconstruction: the phantom study, the Abel phantom."""
