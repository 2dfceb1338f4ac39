"""The KAIST HUBO arm: its data sheet (``data``), modified D-H table (``dh_table``), the
reference paper's numbers (``paper``) and the profile gathering them (``profile.HUBO``)."""
