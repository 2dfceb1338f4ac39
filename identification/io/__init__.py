"""File input and output shared by every stage: atomic writes (``atomic``), JSON read with
one-line errors and values made JSON-safe (``json_file``), where a file came from
(``provenance``: SHA-256 of the inputs), and numeric tables read from CSV and NPZ in
blocks (``table_reader``) and written in blocks (``table_writer``).

The lowest layer: it imports nothing else of ``identification``.
"""
