"""Shared numerical helpers used by several layers (no bicycle physics here)."""
