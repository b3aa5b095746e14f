"""Helpers the test modules of several folders share (tests/ is on sys.path: conftest.py stands there)."""
