"""Reference implementations the shipped code is held against (oracles, kept out of the package)."""
