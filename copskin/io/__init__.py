"""Low-level I/O below every other package (it imports nothing of copskin): atomic file writes
(:mod:`.files`), dataclass configs as plain data with dotted-key overrides (:mod:`.configs`)
and the one HDF5 recording schema (:mod:`.recording`)."""
