"""The fuzz suite (issue 14); a package so its conftest does not shadow tests/conftest.py."""
