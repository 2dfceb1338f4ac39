"""Least-squares estimators of the base parameters on a dense system (``estimators``: OLS,
weighted LS, ridge of paper eq. 26, truncated SVD of eq. 25; the 'poorly identified' rule)
and the validation metrics of predicted against measured torques (``validation``).

May import ``io``, ``compute``, ``signal`` and ``regressor``.
"""
