"""The versioned JSON skill base (to come)."""
