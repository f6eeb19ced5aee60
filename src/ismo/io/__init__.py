"""Input and output: log readers and writers, and the TOML files of gains and bounds.

Depends on every family below it; nothing in the library depends on it except the CLI.
"""
