"""Tests of the PointNet labeller."""
