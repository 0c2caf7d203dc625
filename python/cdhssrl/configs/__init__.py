"""Configuration files shipped with the package (``presets/{smoke,quick,paper}.yaml``)."""
