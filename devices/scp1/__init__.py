"""SCP/1 (resources/firmware/SCP1.md): the driver for stepper-controller arms, and the
simulated controller behind the `simscp://` pyserial URL for tests and the simulated rig."""
