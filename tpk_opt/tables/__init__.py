"""The lookup table's construction: rows at whole motor steps (the scan of a row's step range, the
adaptive confirmation of the rows that miss the target, robust rows over the tolerance box), the rows
inserted where the carrier's interpolation would miss (1-D, its stairs, 2-D) under one stop policy,
the worker processes, and ``build_table()``."""
