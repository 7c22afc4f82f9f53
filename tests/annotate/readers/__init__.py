"""Tests of the demo readers."""
