"""Robot-agnostic adaptive control on Pinocchio models."""
