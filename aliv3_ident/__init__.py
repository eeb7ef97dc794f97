"""aliv3-ident: identify a multirotor's physical model from bench logs (ALIV3 tilt-quadrotor thesis)."""

__version__ = "0.1.0"
