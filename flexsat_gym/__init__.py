"""flexsat_gym: Gymnasium environments for flexible spacecraft control."""

__version__ = "0.1.0"
