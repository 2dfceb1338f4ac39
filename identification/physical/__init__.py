"""Physically consistent estimates: the pseudo-inertia and its log-Cholesky
parametrisation per link (``log_cholesky``), the convex problem at one prior weight
(``problem``) and the estimate with its automatic weight (``estimate``).

May import the layers up to ``streaming``.
"""
