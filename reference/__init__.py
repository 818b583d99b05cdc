"""NumPy references: plain, readable twins of the jaxrtg fast paths. Never imports jit code."""
