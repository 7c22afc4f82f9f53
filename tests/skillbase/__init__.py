"""Tests of `skillbase`: the versioned JSON skill base."""
