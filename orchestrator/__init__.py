"""Generic fmpy co-simulation master, the AUV scenarios, the reproduction and the command line."""
