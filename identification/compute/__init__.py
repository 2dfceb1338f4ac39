"""Process-level compute helpers: the BLAS thread limit (``blas``) and a few persistent
worker processes fed over pipes (``worker_group``).

May import ``identification.io`` only.
"""
