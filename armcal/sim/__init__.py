"""The simulated rig (one world the simulated robot and camera both read) and the studies
run on it (shim study, Monte Carlo)."""
