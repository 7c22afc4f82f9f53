"""Tests of the MCAP and bag readers and the ROS helpers they share."""
