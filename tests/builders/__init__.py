"""Builders of small datasets in their native on-disk formats (generated at test time, never shipped)."""
