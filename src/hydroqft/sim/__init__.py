"""Virtual test rig: sampled-data closed loop, scenarios, metrics."""
