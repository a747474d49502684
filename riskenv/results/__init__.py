"""The ``--out DIR`` of a run: its files (written atomically), the table, reading
back, the lock, the figures and the report."""
