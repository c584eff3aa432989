"""The physics of Ch. 2, one component per module, assembled in :mod:`.model`."""
