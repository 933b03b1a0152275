"""Shipped world files (``--world NAME``): see docs/interface.md, "World files"."""
