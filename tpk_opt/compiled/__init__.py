"""The optional compiled cache of CasADi functions: explicit, content-keyed, never fatal (the C library
of the design path's batch functions, the serialised functions a fresh process loads instead of
building them, and clearing only what the cache made). Imports nothing of tpk_opt but ``core``."""
