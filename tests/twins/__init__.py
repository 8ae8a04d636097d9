"""Brute-force twins: slow, obviously correct references that the tests hold the fast code to."""
