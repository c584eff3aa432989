"""Studies: workflows that drive the engines (the design loop closed through the rig,
the QFT design report)."""
