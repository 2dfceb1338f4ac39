"""Identification and validation of long logs in bounded memory: the regression system
reduced to small triangular factors (``reduction``), the estimators on it
(``reduced_estimators``) and the blockwise build, filter and fold of W (``stream``).

May import the layers up to ``logs``.
"""
