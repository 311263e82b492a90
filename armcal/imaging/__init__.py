"""Pictures: finding the lights (detection, binary spots), rendering simulated pictures,
camera intrinsics, and the record of one picture (`Observation`)."""
