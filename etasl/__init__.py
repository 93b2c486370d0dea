"""eTaSL in Python."""
