"""The contact controller's stability certificate (Ch. 6): per-mode Lyapunov
functions, the dwell-time bound, the switch events and the certify entry point."""
