"""Shipped scenario files (TOML), one per experiment of the paper."""
