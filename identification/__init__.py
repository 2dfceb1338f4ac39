"""Robot-agnostic dynamic identification on Pinocchio models.

Nothing in this package knows about a particular robot: every function takes a
``pinocchio.Model`` (and arrays in SI units).
"""
