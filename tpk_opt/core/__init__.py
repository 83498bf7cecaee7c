"""The vocabulary every room shares: typed errors, the status of settings and rows, the CasADi backend
helpers, process pools that end with their command, and the text and output files (the one writer of
every file a command writes). Imports nothing else of tpk_opt."""
