"""Tests of the LeRobot reader and its helpers."""
