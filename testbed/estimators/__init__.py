"""State estimators: each is valid from construction and exposes its estimate ``x``."""
